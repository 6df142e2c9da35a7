"""Sans-I/O tests of the MAVLink shell (SERIAL_CONTROL, device SHELL): bytes typed in, console text out.

A simulated vehicle (in-process, fake clocks) is driven through ``MavlinkVehicle.handle`` / ``poll`` as the
UDP shell would; SERIAL_CONTROL messages are built as PX4's ``Tools/mavlink_shell.py`` and MAVProxy's ``nsh``
module build them (70-byte data, flags RESPOND | EXCLUSIVE [| MULTI]).
"""
import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink import shell as sh
from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

PEER = ("gcs", ("127.0.0.1", 40001))
RESPOND = M.SERIAL_CONTROL_FLAG_RESPOND | M.SERIAL_CONTROL_FLAG_EXCLUSIVE


def serial_control(data: bytes, flags=RESPOND, device=M.SERIAL_CONTROL_DEV_SHELL):
    m = M.MAVLink_serial_control_message(device, flags, 0, 0, len(data), list(data) + [0] * (70 - len(data)))
    m._header = M.MAVLink_header(m.id, 0, 0, 0, 0, 255, 190)
    return m


class Console:
    """A terminal on the vehicle's shell: ``type(text)`` sends it in 70-byte messages, returns what came back."""

    def __init__(self, veh, v):
        self.veh, self.v = veh, v
        self.outs = []

    def send(self, data: bytes, flags=RESPOND, device=M.SERIAL_CONTROL_DEV_SHELL):
        out = self.v.handle(serial_control(data, flags, device), self.veh.t_us, 50.0, PEER, "gcs")
        self.outs += out
        return out

    def type(self, text: str, flags=RESPOND, drain=True) -> str:
        b = text.encode()
        replies = []
        for i in range(0, max(1, len(b)), 70):
            replies += self.send(b[i:i + 70], flags)
        if drain:
            replies += self.drain()
        return self.text(replies)

    def drain(self):
        got = []
        for _ in range(1000):
            o = [x for x in self.v.poll(self.veh.t_us, 50.0) if x.msg.get_type() == "SERIAL_CONTROL"]
            if not o:
                break
            got += o
        return got

    @staticmethod
    def text(outs) -> str:
        return b"".join(bytes(o.msg.data[:o.msg.count]) for o in outs if o.msg.get_type() == "SERIAL_CONTROL").decode()


@pytest.fixture(scope="module")
def flying_ready():
    params = build_registry({"MIS_TAKEOFF_ALT": 5.0})
    veh = make_vehicle(SimConfig(seed=2, sensor_preset="px4_gazebo"), params, truth_control=False)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    veh.run_for(8.0, on_status=v.on_status)
    return veh, v


@pytest.fixture()
def con(flying_ready):
    veh, v = flying_ready
    v.shell.sessions.clear()
    c = Console(veh, v)
    c.type("\n")
    return c


def test_first_message_starts_a_shell_with_banner_and_prompt(flying_ready):
    veh, v = flying_ready
    v.shell.sessions.clear()
    c = Console(veh, v)
    out = c.send(b"\n")
    assert out and all(o.peer == PEER for o in out)
    m = out[0].msg
    assert m.get_type() == "SERIAL_CONTROL" and m.device == 10 and m.flags == M.SERIAL_CONTROL_FLAG_REPLY
    text = Console.text(out)
    assert "NuttShell (NSH)" in text and text.endswith("nsh> \nnsh> ")


def test_echo_backspace_and_line_end(con):
    assert con.type("ecx", drain=False) == "ecx"               # each character echoed
    assert con.type("\x7f", drain=False) == "\b\x1b[K"          # DEL erases the x
    assert con.type("hx", drain=False) == "hx"
    assert con.type("\x08o hi\r\n") == "\b\x1b[Ko hi\nhi\nnsh> "  # BS too; CR LF is one line end
    assert con.type("ver hw\r") == "ver hw\nHW arch: PX4_SITL\nnsh> "
    assert con.type("\n") == ""                                 # the LF of a CR LF split over two messages
    assert con.type("\n") == "\nnsh> "                          # another LF: an empty line


def test_escape_sequences_and_control_characters_are_skipped(con):
    assert con.type("\x1b[A\x1b[Becho a\x01b\n") == "echo ab\nab\nnsh> "


def test_ctrl_c_drops_the_line(con):
    assert con.type("param sh\x03") == "param sh^C\nnsh> "
    assert con.type("\n") == "\nnsh> "


def test_output_is_chunked_in_70_byte_replies_and_the_rest_comes_with_poll(con):
    out = con.send(b"param show\n")
    assert len(out) == sh.BURST_MSGS                             # a burst now ...
    rest = con.drain()                                           # ... the rest on the next polls
    msgs = [o.msg for o in out + rest]
    assert all(m.count <= 70 and len(m.data) == 70 for m in msgs)
    assert all(m.count == 70 for m in msgs[:-1])
    text = Console.text(out + rest)
    assert text.startswith("param show\nSymbols:") and "MPC_XY_CRUISE" in text and text.endswith("nsh> ")
    n = len(con.v.params)
    assert text.count("\nx ") == n and f" {n}/{n} parameters used." in text


def test_a_line_longer_than_one_message_is_assembled(con):
    word = "x" * 150
    text = con.type(f"echo {word}\n")
    assert text == f"echo {word}\n{word}\nnsh> "


def test_without_respond_the_shell_closes_and_a_new_one_starts_fresh(con):
    con.type("echo ab", drain=False)
    assert con.send(b"", flags=0) == []                          # PX4: no response wanted = shell no longer used
    assert "gcs" not in con.v.shell.sessions
    text = con.type("cd\n")
    assert text.startswith("\nNuttShell") and "nsh: cd: command not found" in text   # the old line is gone


def test_replies_and_other_devices_are_ignored(con):
    assert con.send(b"help\n", flags=M.SERIAL_CONTROL_FLAG_REPLY | RESPOND) == []
    assert con.send(b"help\n", device=M.SERIAL_CONTROL_DEV_TELEM1) == []
    assert con.drain() == []


def test_help_ver_and_unknown_command(con):
    text = con.type("help\n")
    for name in ("commander", "listener", "param", "ver", "ekf2"):
        assert name in text
    text = con.type("ver all\n")
    assert "HW arch: PX4_SITL" in text and "PX4 version: Release 1.16.0 (17826047)" in text and "\nOS: " in text
    assert "nsh: foo: command not found\n" in con.type("foo bar\n")


def test_param_show_pattern_get_and_set(con):
    text = con.type("param show mpc_xy_*\n")
    lines = [s for s in text.splitlines() if s.startswith("x ")]
    assert lines and all(" MPC_XY_" in s for s in lines)
    assert any(s.startswith("x   MPC_XY_CRUISE [") and s.endswith(": 5.0000") for s in lines)
    con.outs.clear()
    assert "MPC_XY_CRUISE: curr: 5.0000 -> new: 6.5000" in con.type("param set MPC_XY_CRUISE 6.5\n")
    assert con.v.params["MPC_XY_CRUISE"] == 6.5
    (pv,) = [o for o in con.outs if o.msg.get_type() == "PARAM_VALUE"]   # announced to every link
    assert pv.peer is None and pv.msg.param_id == "MPC_XY_CRUISE" and pv.msg.param_value == 6.5
    assert "x * MPC_XY_CRUISE" in con.type("param show -c\n")
    assert con.type("param get MPC_XY_CRUISE\n") == "param get MPC_XY_CRUISE\n6.5000\nnsh> "
    assert "ERROR [param] Parameter NOPE not found." in con.type("param set NOPE 1\n")
    assert "ERROR [param]" in con.type("param set MPC_XY_CRUISE 1e9\n")
    assert con.v.params["MPC_XY_CRUISE"] == 6.5
    con.type("param set MPC_XY_CRUISE 5\n")


def test_ekf2_status_prints_flags_and_test_ratios(con):
    for cmd in ("ekf2 status\n", "ekf status\n"):
        text = con.type(cmd)
        assert "attitude: 1, local position: 1, global position: 1" in text
        assert "solution status: 0x" in text and "pos_horiz_abs" in text and "test ratios: vel " in text


@pytest.mark.parametrize("topic,field", [
    ("vehicle_status", "nav_state: 4"), ("vehicle_local_position", "xy_valid: True"),
    ("vehicle_attitude", "q: ["), ("battery_status", "voltage_v: "),
    ("sensor_combined", "accelerometer_m_s2: ["), ("vehicle_gps_position", "latitude_deg: 47.39"),
])
def test_listener_prints_a_topic_like_px4(con, topic, field):
    text = con.type(f"listener {topic}\n")
    assert f"\nTOPIC: {topic}\n {topic}\n    timestamp: " in text and "seconds ago)" in text
    assert f"    {field}" in text and text.endswith("nsh> ")


def test_listener_unknown_topic(con):
    assert "Topic foo did not match any known topics" in con.type("listener foo\n")


def test_listener_n_prints_one_message_per_new_status_then_the_prompt(con):
    text = con.type("listener vehicle_attitude 3\n")
    assert text.count("\n vehicle_attitude\n") == 1 and not text.endswith("nsh> ")
    assert Console.text(con.drain()) == ""                      # no newer status yet
    texts = []
    for _ in range(2):
        con.veh.run_for(0.004, on_status=con.v.on_status)
        texts.append(Console.text(con.drain()))
    assert texts[0].count(" vehicle_attitude\n    timestamp: ") == 1 and not texts[0].endswith("nsh> ")
    assert texts[1].count(" vehicle_attitude\n    timestamp: ") == 1 and texts[1].endswith("nsh> ")
    con.type("listener vehicle_status -n 50\n")
    assert con.type("\x03").endswith("^C\nnsh> ")               # Ctrl-C stops it
    con.veh.run_for(0.004, on_status=con.v.on_status)
    assert Console.text(con.drain()) == ""


def test_commander_status_and_mode_errors(con):
    text = con.type("commander status\n")
    assert "INFO  [commander] Disarmed" in text and "navigation mode: Hold" in text and "in failsafe: no" in text
    assert "argument auto:dance unsupported" in con.type("commander mode auto:dance\n")
    assert "Usage: commander" in con.type("commander\n")


def test_commander_takeoff_arms_and_climbs_then_land_and_disarm():
    params = build_registry({"MIS_TAKEOFF_ALT": 5.0})
    veh = make_vehicle(SimConfig(seed=2, sensor_preset="px4_gazebo"), params, truth_control=True)
    v = MavlinkVehicle(veh.stack, params, 1, 1, 13)
    veh.run_for(2.0, on_status=v.on_status)
    c = Console(veh, v)
    c.type("\n")
    text = c.type("commander takeoff\n")
    assert "takeoff: accepted" in text and "arm: accepted" in text
    st = veh.stack.status
    assert st.armed and st.mode == Mode.TAKEOFF
    veh.run_for(10.0, on_status=v.on_status)
    assert abs(-veh.sim.x[2] - 5.0) < 0.3
    assert "mode auto:loiter: accepted" in c.type("commander mode auto:loiter\n")
    assert "disarm denied" in c.type("commander disarm\n")                   # in the air, without -f
    assert "land: accepted" in c.type("commander land\n")
    assert veh.stack.status.mode == Mode.LAND
    veh.run_for(15.0, on_status=v.on_status)
    st = veh.stack.status
    assert st.landed
    if st.armed:
        assert "disarm: accepted" in c.type("commander disarm\n")
    assert not veh.stack.status.armed
    assert "arm: accepted" in c.type("commander arm\n") and veh.stack.status.armed
    assert "disarm: accepted" in c.type("commander disarm\n") and not veh.stack.status.armed
