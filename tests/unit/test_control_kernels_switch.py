"""Flying the control kernels compiled or in Python gives the same flight bit for bit, also when
:func:`autopilot.control.inner_kernel.set_compiled_default` switches them mid-flight (the cold-cache start-up:
Python first, compiled once a child process has filled numba's cache).

Two vehicles fly the same takeoff and 20 m reposition on the EKF (sensor noise on), ticked alternately: one always
compiled, the other switching between the forms every 0.8 s; the motor outputs and the estimate agree at every
control tick (``float.hex``).
"""
import pytest

from autopilot.control import inner_kernel
from autopilot.frames import ned_to_lla
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Reposition, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


def _vehicle():
    p = build_registry()
    p.set("MIS_TAKEOFF_ALT", 5.0)
    return make_vehicle(SimConfig(airframe="hexa_x", seed=3, sensor_preset="px4_gazebo"), p)


def _key(st):
    return [m.hex() for m in st.motors] + [float(v).hex() for v in st.state.pos_ned_m]


@pytest.mark.skipif(not inner_kernel.JITABLE, reason="numba is not installed")
def test_switching_kernels_mid_flight_changes_nothing():
    default = inner_kernel.compiled_default()
    try:
        a, b = _vehicle(), _vehicle()
        on = False

        def tick_both():
            inner_kernel.set_compiled_default(True)
            sa = a.tick()
            inner_kernel.set_compiled_default(on)
            return sa, b.tick()
        for _ in range(40):                         # the EKF needs a few seconds to align (both vehicles alike)
            for _ in range(125):
                tick_both()
            ra, rb = a.command(Arm()).result, b.command(Arm()).result
            assert ra == rb
            if ra == 0:
                break
        assert ra == 0
        for v in (a, b):
            v.command(Takeoff())
        home = a.sim.cfg.home_lla
        for k in range(250 * 24):
            if k == 250 * 10:
                lat, lon, _ = ned_to_lla(20.0, 5.0, 0.0, *home)
                for v in (a, b):
                    v.command(Reposition(lat, lon, home[2] + 5.0, float("nan")))
            if k % 200 == 0:
                on = not on
            sa, sb = tick_both()
            assert _key(sa) == _key(sb), k
        assert abs(a.sim.x[0] - 20.0) < 5.0        # it flew the leg (both did)
    finally:
        inner_kernel.set_compiled_default(default)
