"""PX4 v1.15 uORB message formats of the topics the ULog logger writes (data, no code).

Each entry is the ULog format string of one topic, ``"type name;type[n] name;..."`` exactly as PX4
v1.15.3 writes it in its ``F`` (format) messages -- field names, types, array sizes and the
``_padding0`` bytes that keep PX4's sizes -- taken from the format section of a real PX4 v1.15.3 SITL log
(``shared/data/px4_v1_15_3/flow3_mission_rtl.ulg``; ``tests/unit/test_ulog.py`` compares them with it).
The ``*_groundtruth`` topics use the formats of their estimated counterparts, as PX4 SITL does.
"""
from __future__ import annotations

FORMATS: dict[str, str] = {
    "vehicle_attitude": ('uint64_t timestamp;uint64_t timestamp_sample;float[4] q;'
        'float[4] delta_q_reset;uint8_t quat_reset_counter;uint8_t[7] _padding0;'),
    "vehicle_local_position": ('uint64_t timestamp;uint64_t timestamp_sample;uint64_t ref_timestamp;'
        'double ref_lat;double ref_lon;float x;float y;float z;float[2] delta_xy;'
        'float delta_z;float vx;float vy;float vz;float z_deriv;float[2] delta_vxy;'
        'float delta_vz;float ax;float ay;float az;float heading;float heading_var;'
        'float unaided_heading;float delta_heading;float tilt_var;float ref_alt;'
        'float dist_bottom;float eph;float epv;float evh;float evv;float vxy_max;'
        'float vz_max;float hagl_min;float hagl_max;bool xy_valid;bool z_valid;'
        'bool v_xy_valid;bool v_z_valid;uint8_t xy_reset_counter;'
        'uint8_t z_reset_counter;uint8_t vxy_reset_counter;uint8_t vz_reset_counter;'
        'uint8_t heading_reset_counter;bool heading_good_for_control;bool xy_global;'
        'bool z_global;bool dist_bottom_valid;uint8_t dist_bottom_sensor_bitfield;'
        'bool dead_reckoning;uint8_t[5] _padding0;'),
    "vehicle_global_position": ('uint64_t timestamp;uint64_t timestamp_sample;double lat;double lon;float alt;'
        'float alt_ellipsoid;float delta_alt;float eph;float epv;float terrain_alt;'
        'uint8_t lat_lon_reset_counter;uint8_t alt_reset_counter;'
        'bool terrain_alt_valid;bool dead_reckoning;uint8_t[4] _padding0;'),
    "vehicle_gps_position": ('uint64_t timestamp;uint64_t timestamp_sample;double latitude_deg;'
        'double longitude_deg;double altitude_msl_m;double altitude_ellipsoid_m;'
        'uint64_t time_utc_usec;uint32_t device_id;float s_variance_m_s;'
        'float c_variance_rad;float eph;float epv;float hdop;float vdop;'
        'int32_t noise_per_ms;int32_t jamming_indicator;float vel_m_s;float vel_n_m_s;'
        'float vel_e_m_s;float vel_d_m_s;float cog_rad;int32_t timestamp_time_relative;'
        'float heading;float heading_offset;float heading_accuracy;'
        'float rtcm_injection_rate;uint16_t automatic_gain_control;uint8_t fix_type;'
        'uint8_t jamming_state;uint8_t spoofing_state;bool vel_ned_valid;'
        'uint8_t satellites_used;uint8_t selected_rtcm_instance;bool rtcm_crc_failed;'
        'uint8_t rtcm_msg_used;uint8_t[2] _padding0;'),
    "sensor_gps": ('uint64_t timestamp;uint64_t timestamp_sample;double latitude_deg;'
        'double longitude_deg;double altitude_msl_m;double altitude_ellipsoid_m;'
        'uint64_t time_utc_usec;uint32_t device_id;float s_variance_m_s;'
        'float c_variance_rad;float eph;float epv;float hdop;float vdop;'
        'int32_t noise_per_ms;int32_t jamming_indicator;float vel_m_s;float vel_n_m_s;'
        'float vel_e_m_s;float vel_d_m_s;float cog_rad;int32_t timestamp_time_relative;'
        'float heading;float heading_offset;float heading_accuracy;'
        'float rtcm_injection_rate;uint16_t automatic_gain_control;uint8_t fix_type;'
        'uint8_t jamming_state;uint8_t spoofing_state;bool vel_ned_valid;'
        'uint8_t satellites_used;uint8_t selected_rtcm_instance;bool rtcm_crc_failed;'
        'uint8_t rtcm_msg_used;uint8_t[2] _padding0;'),
    "sensor_combined": ('uint64_t timestamp;float[3] gyro_rad;uint32_t gyro_integral_dt;'
        'int32_t accelerometer_timestamp_relative;float[3] accelerometer_m_s2;'
        'uint32_t accelerometer_integral_dt;uint8_t accelerometer_clipping;'
        'uint8_t gyro_clipping;uint8_t accel_calibration_count;'
        'uint8_t gyro_calibration_count;'),
    "vehicle_attitude_setpoint": ('uint64_t timestamp;float roll_body;float pitch_body;float yaw_body;'
        'float yaw_sp_move_rate;float[4] q_d;float[3] thrust_body;bool reset_integral;'
        'bool fw_control_yaw_wheel;uint8_t[2] _padding0;'),
    "vehicle_rates_setpoint": ('uint64_t timestamp;float roll;float pitch;float yaw;float[3] thrust_body;'
        'bool reset_integral;uint8_t[7] _padding0;'),
    "vehicle_thrust_setpoint": ('uint64_t timestamp;uint64_t timestamp_sample;float[3] xyz;'
        'uint8_t[4] _padding0;'),
    "trajectory_setpoint": ('uint64_t timestamp;float[3] position;float[3] velocity;float[3] acceleration;'
        'float[3] jerk;float yaw;float yawspeed;'),
    "actuator_motors": ('uint64_t timestamp;uint64_t timestamp_sample;float[12] control;'
        'uint16_t reversible_flags;uint8_t[6] _padding0;'),
    "vehicle_status": ('uint64_t timestamp;uint64_t armed_time;uint64_t takeoff_time;'
        'uint64_t nav_state_timestamp;uint32_t valid_nav_states_mask;'
        'uint32_t can_set_nav_states_mask;uint16_t failure_detector_status;'
        'uint8_t arming_state;uint8_t latest_arming_reason;'
        'uint8_t latest_disarming_reason;uint8_t nav_state_user_intention;'
        'uint8_t nav_state;uint8_t executor_in_charge;uint8_t hil_state;'
        'uint8_t vehicle_type;bool failsafe;bool failsafe_and_user_took_over;'
        'uint8_t failsafe_defer_state;bool gcs_connection_lost;'
        'uint8_t gcs_connection_lost_counter;bool high_latency_data_link_lost;'
        'bool is_vtol;bool is_vtol_tailsitter;bool in_transition_mode;'
        'bool in_transition_to_fw;uint8_t system_type;uint8_t system_id;'
        'uint8_t component_id;bool safety_button_available;bool safety_off;'
        'bool power_input_valid;bool usb_connected;bool open_drone_id_system_present;'
        'bool open_drone_id_system_healthy;bool parachute_system_present;'
        'bool parachute_system_healthy;bool avoidance_system_required;'
        'bool avoidance_system_valid;bool rc_calibration_in_progress;'
        'bool calibration_enabled;bool pre_flight_checks_pass;uint8_t[4] _padding0;'),
    "vehicle_land_detected": ('uint64_t timestamp;bool freefall;bool ground_contact;bool maybe_landed;'
        'bool landed;bool in_ground_effect;bool in_descend;bool has_low_throttle;'
        'bool vertical_movement;bool horizontal_movement;bool rotational_movement;'
        'bool close_to_ground_or_skipped_check;bool at_rest;uint8_t[4] _padding0;'),
    "estimator_status": ('uint64_t timestamp;uint64_t timestamp_sample;uint64_t control_mode_flags;'
        'float[3] output_tracking_error;uint32_t filter_fault_flags;'
        'float pos_horiz_accuracy;float pos_vert_accuracy;float mag_test_ratio;'
        'float vel_test_ratio;float pos_test_ratio;float hgt_test_ratio;'
        'float tas_test_ratio;float hagl_test_ratio;float beta_test_ratio;'
        'float time_slip;uint32_t accel_device_id;uint32_t gyro_device_id;'
        'uint32_t baro_device_id;uint32_t mag_device_id;float mag_inclination_deg;'
        'float mag_inclination_ref_deg;float mag_strength_gs;float mag_strength_ref_gs;'
        'uint16_t gps_check_fail_flags;uint16_t innovation_check_flags;'
        'uint16_t solution_status_flags;uint8_t reset_count_vel_ne;'
        'uint8_t reset_count_vel_d;uint8_t reset_count_pos_ne;'
        'uint8_t reset_count_pod_d;uint8_t reset_count_quat;'
        'bool pre_flt_fail_innov_heading;bool pre_flt_fail_innov_vel_horiz;'
        'bool pre_flt_fail_innov_vel_vert;bool pre_flt_fail_innov_height;'
        'bool pre_flt_fail_mag_field_disturbed;uint8_t health_flags;'
        'uint8_t timeout_flags;uint8_t[6] _padding0;'),
    "estimator_innovations": ('uint64_t timestamp;uint64_t timestamp_sample;float[2] gps_hvel;float gps_vvel;'
        'float[2] gps_hpos;float gps_vpos;float[2] ev_hvel;float ev_vvel;'
        'float[2] ev_hpos;float ev_vpos;float rng_vpos;float baro_vpos;'
        'float[2] aux_hvel;float[2] flow;float[2] terr_flow;float heading;'
        'float[3] mag_field;float[3] gravity;float[2] drag;float airspeed;float beta;'
        'float hagl;float hagl_rate;uint8_t[4] _padding0;'),
    "estimator_innovation_test_ratios": ('uint64_t timestamp;uint64_t timestamp_sample;float[2] gps_hvel;float gps_vvel;'
        'float[2] gps_hpos;float gps_vpos;float[2] ev_hvel;float ev_vvel;'
        'float[2] ev_hpos;float ev_vpos;float rng_vpos;float baro_vpos;'
        'float[2] aux_hvel;float[2] flow;float[2] terr_flow;float heading;'
        'float[3] mag_field;float[3] gravity;float[2] drag;float airspeed;float beta;'
        'float hagl;float hagl_rate;uint8_t[4] _padding0;'),
    "estimator_innovation_variances": ('uint64_t timestamp;uint64_t timestamp_sample;float[2] gps_hvel;float gps_vvel;'
        'float[2] gps_hpos;float gps_vpos;float[2] ev_hvel;float ev_vvel;'
        'float[2] ev_hpos;float ev_vpos;float rng_vpos;float baro_vpos;'
        'float[2] aux_hvel;float[2] flow;float[2] terr_flow;float heading;'
        'float[3] mag_field;float[3] gravity;float[2] drag;float airspeed;float beta;'
        'float hagl;float hagl_rate;uint8_t[4] _padding0;'),
    "hover_thrust_estimate": ('uint64_t timestamp;uint64_t timestamp_sample;float hover_thrust;float hover_thrust_var;'
        'float accel_innov;float accel_innov_var;float accel_innov_test_ratio;float accel_noise_var;bool valid;'
        'uint8_t[7] _padding0;'),
    "battery_status": ('uint64_t timestamp;float voltage_v;float voltage_filtered_v;float current_a;'
        'float current_filtered_a;float current_average_a;float discharged_mah;'
        'float remaining;float scale;float time_remaining_s;float temperature;'
        'float[14] voltage_cell_v;float max_cell_voltage_delta;uint32_t custom_faults;'
        'float average_power;float available_energy;float full_charge_capacity_wh;'
        'float remaining_capacity_wh;float design_capacity;float nominal_voltage;'
        'uint16_t capacity;uint16_t cycle_count;uint16_t average_time_to_empty;'
        'uint16_t serial_number;uint16_t manufacture_date;uint16_t state_of_health;'
        'uint16_t max_error;uint16_t interface_error;uint16_t faults;'
        'uint16_t average_time_to_full;uint16_t over_discharge_count;bool connected;'
        'uint8_t cell_count;uint8_t source;uint8_t priority;uint8_t id;'
        'bool is_powering_off;bool is_required;uint8_t warning;uint8_t mode;'
        'uint8_t[1] _padding0;'),
    "manual_control_setpoint": ('uint64_t timestamp;uint64_t timestamp_sample;float roll;float pitch;float yaw;'
        'float throttle;float flaps;float aux1;float aux2;float aux3;float aux4;'
        'float aux5;float aux6;uint16_t buttons;bool valid;uint8_t data_source;'
        'bool sticks_moving;uint8_t[7] _padding0;'),
    "vehicle_attitude_groundtruth": ('uint64_t timestamp;uint64_t timestamp_sample;float[4] q;'
        'float[4] delta_q_reset;uint8_t quat_reset_counter;uint8_t[7] _padding0;'),
    "vehicle_local_position_groundtruth": ('uint64_t timestamp;uint64_t timestamp_sample;uint64_t ref_timestamp;'
        'double ref_lat;double ref_lon;float x;float y;float z;float[2] delta_xy;'
        'float delta_z;float vx;float vy;float vz;float z_deriv;float[2] delta_vxy;'
        'float delta_vz;float ax;float ay;float az;float heading;float heading_var;'
        'float unaided_heading;float delta_heading;float tilt_var;float ref_alt;'
        'float dist_bottom;float eph;float epv;float evh;float evv;float vxy_max;'
        'float vz_max;float hagl_min;float hagl_max;bool xy_valid;bool z_valid;'
        'bool v_xy_valid;bool v_z_valid;uint8_t xy_reset_counter;'
        'uint8_t z_reset_counter;uint8_t vxy_reset_counter;uint8_t vz_reset_counter;'
        'uint8_t heading_reset_counter;bool heading_good_for_control;bool xy_global;'
        'bool z_global;bool dist_bottom_valid;uint8_t dist_bottom_sensor_bitfield;'
        'bool dead_reckoning;uint8_t[5] _padding0;'),
    "vehicle_global_position_groundtruth": ('uint64_t timestamp;uint64_t timestamp_sample;double lat;double lon;float alt;'
        'float alt_ellipsoid;float delta_alt;float eph;float epv;float terrain_alt;'
        'uint8_t lat_lon_reset_counter;uint8_t alt_reset_counter;'
        'bool terrain_alt_valid;bool dead_reckoning;uint8_t[4] _padding0;'),
    "vehicle_angular_velocity_groundtruth": ('uint64_t timestamp;uint64_t timestamp_sample;float[3] xyz;'
        'float[3] xyz_derivative;'),
}
