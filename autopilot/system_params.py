"""System-level parameters QGroundControl's PX4 plugin expects (mavlink_surface.md §6.5)."""
from autopilot.params import INT32, ParamDef

PARAMS = (
    ParamDef("SYS_AUTOSTART", 4001, 0, 9999999, "", "Airframe id (PX4 numbering; 6001 = generic hexa X)", INT32),
    ParamDef("SYS_AUTOCONFIG", 0, 0, 2, "", "Reset parameters on next boot", INT32),
    ParamDef("SYS_HITL", 0, -1, 2, "", "Hardware-in-the-loop mode", INT32),
    ParamDef("SYS_FAILURE_EN", 0, 0, 1, "", "Enable failure injection (MAV_CMD_INJECT_FAILURE)", INT32),
    ParamDef("SYS_HAS_NUM_GNSS", 0, 0, 2, "", "Required number of GNSS receivers", INT32),
    ParamDef("MAV_SYS_ID", 1, 1, 250, "", "MAVLink system id", INT32),
    ParamDef("MAV_COMP_ID", 1, 1, 250, "", "MAVLink component id", INT32),
    ParamDef("MAV_TYPE", 13, 0, 40, "", "MAVLink vehicle type", INT32),
    ParamDef("CAL_GYRO0_ID", 1310988, 0, 2 ** 31 - 1, "", "Gyro 0 calibration device id", INT32),
    ParamDef("CAL_ACC0_ID", 1310988, 0, 2 ** 31 - 1, "", "Accelerometer 0 calibration device id", INT32),
    ParamDef("CAL_MAG0_ID", 197388, 0, 2 ** 31 - 1, "", "Magnetometer 0 calibration device id", INT32),
    ParamDef("SENS_BOARD_ROT", 0, 0, 40, "", "Board rotation", INT32),
)
