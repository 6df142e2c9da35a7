"""Sans-I/O tests of MAVLink 2 signing (issue 12): the ground station is pymavlink's OWN signing.

The ground side is a ``pymavlink.dialects.v20.common.MAVLink`` object with ``signing.secret_key``,
``sign_outgoing``, ``link_id`` and ``timestamp`` set, as MAVProxy's ``signing`` module does.  The vehicle
side is the chain the UDP shell runs: Parser -> SigningGate.admit -> MavlinkVehicle.handle -> Codec ->
SigningGate.sign.  Time is a fake clock (a unix time turned into signing timestamps).
"""
import hashlib
import json
import os
from types import SimpleNamespace

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.codec import Codec, Parser
from autopilot.mavlink.signing import (STALE_TICKS, Refusal, SigningConfigError, SigningPolicy, key_from_hex,
                                       key_from_passphrase, parse_policies, sign_frame, signing_timestamp)
from autopilot.mavlink.signing_gate import SetupResult, SigningGate
from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.param_table import build_registry
from autopilot.shell.signing_service import SigningConfig, SigningService, read_key_file, signing_config_from_args
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

KEY = key_from_passphrase("correct horse")
WRONG = key_from_passphrase("battery staple")
T0_UNIX = 1_750_000_000.0                 # the fake wall clock, unix s
LOOP = ("127.0.0.1", 40000)
REMOTE = ("192.0.2.7", 40000)
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


class _Sink:
    def __init__(self):
        self.data = b""

    def write(self, b):
        self.data += bytes(b)


class Ground:
    """A ground station signing with pymavlink itself (or not at all with ``key=None``)."""

    def __init__(self, key=KEY, unix_s=T0_UNIX, link_id=3, sysid=245, compid=190):
        self.sink = _Sink()
        self.mav = M.MAVLink(self.sink, srcSystem=sysid, srcComponent=compid)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id
            self.mav.signing.timestamp = signing_timestamp(unix_s)

    def frame(self, msg) -> bytes:
        self.sink.data = b""
        self.mav.send(msg)
        return self.sink.data

    def arm(self, arm=1.0) -> bytes:
        return self.frame(M.MAVLink_command_long_message(1, 1, ARM, 0, arm, 0, 0, 0, 0, 0, 0))

    def setup(self, key: bytes, target=1, initial_ts=0) -> bytes:
        return self.frame(M.MAVLink_setup_signing_message(target, 1, key, initial_ts))


class Rig:
    """The vehicle behind its signing gate, as the UDP shell composes them, on a fake clock."""

    def __init__(self, policies, key=KEY):
        params = build_registry({"MIS_TAKEOFF_ALT": 5.0})
        self.sim = make_vehicle(SimConfig(seed=2, sensor_preset="px4_gazebo"), params, truth_control=True)
        self.v = MavlinkVehicle(self.sim.stack, params, 1, 1, 13)
        self.v.truth = self.sim.sim.ground_truth()
        self.sim.run_for(2.0)
        self.gate = SigningGate(policies, key, sysid=1)
        self.codec = Codec(1, 1)
        self.unix_s = T0_UNIX
        self.handled = []

    @property
    def now_ts(self):
        return signing_timestamp(self.unix_s)

    def deliver(self, frame: bytes, link="api", addr=LOOP) -> list[bytes]:
        """Received bytes -> the frames sent back on ``link``."""
        out = []
        for msg in Parser().feed(frame):
            if not self.gate.admit(link, msg, self.now_ts, peer_loopback=addr[0].startswith("127."),
                                   armed=self.v.st.armed):
                continue
            self.handled.append(msg.get_type())
            for o in self.v.handle(msg, self.sim.t_us, 100.0, (link, addr), link):
                out.append(self.gate.sign(link, self.codec.encode(o.msg), self.now_ts))
        return out


def acks(frames, key=KEY):
    """COMMAND_ACKs among our frames, parsed by pymavlink (with ``key``: verified, raising on a bad one)."""
    rx = M.MAVLink(None)
    rx.signing.secret_key = key
    out = []
    for f in frames:
        out += [m for m in (rx.parse_buffer(f) or []) if m.get_type() == "COMMAND_ACK"]
    return out


def required():
    return Rig({"gcs": SigningPolicy.REQUIRED, "api": SigningPolicy.REQUIRED})


# ------------------------------------------------------------------------------------------ pure helpers
def test_keys_from_hex_and_passphrase():
    # Given the MAVProxy convention, When a passphrase is turned into a key, Then it is SHA-256 of the text
    assert key_from_passphrase("X") == hashlib.sha256(b"X").digest()
    assert key_from_hex(" " + KEY.hex().upper() + "\n") == KEY
    for bad in ("", "00" * 31, "zz" * 32, "00" * 33):
        with pytest.raises(SigningConfigError):
            key_from_hex(bad)


def test_policy_text():
    assert parse_policies("gcs=required,api=sign_only") == {"gcs": SigningPolicy.REQUIRED,
                                                            "api": SigningPolicy.SIGN_ONLY}
    assert parse_policies("api=required")["gcs"] is SigningPolicy.OFF
    for bad in ("api=maybe", "radio=required", "api"):
        with pytest.raises(SigningConfigError):
            parse_policies(bad)


def test_our_signing_matches_pymavlink_byte_for_byte():
    # Given the same key, link id and timestamp, When we sign an unsigned frame, Then pymavlink's own frame results
    g = Ground(link_id=1)
    ts = g.mav.signing.timestamp
    signed = g.arm()
    unsigned = Ground(key=None).arm()
    assert sign_frame(unsigned, KEY, 1, ts) == signed


# ------------------------------------------------------------------------------------------ required
def test_required_right_key_arms_and_the_ack_verifies_with_pymavlink():
    rig = required()
    # When a correctly signed arm arrives
    out = rig.deliver(Ground().arm())
    # Then it is ACKed ACCEPTED, the ACK is signed and verifies with pymavlink holding the key
    (ack,) = acks(out)
    assert ack.result == M.MAV_RESULT_ACCEPTED and ack.get_signed()
    assert rig.v.st.armed
    # and a ground station with another key rejects our frames
    with pytest.raises(M.MAVError):
        acks(out, key=WRONG)


@pytest.mark.parametrize("case", ["wrong_key", "unsigned", "stale"])
def test_required_refuses_without_state_change(case):
    rig = required()
    before = rig.gate.snapshot()
    frame = {"wrong_key": lambda: Ground(key=WRONG).arm(),
             "unsigned": lambda: Ground(key=None).arm(),
             "stale": lambda: Ground(unix_s=T0_UNIX - 61.0).arm()}[case]()
    # When the frame arrives, Then nothing answers, nothing is handled, nothing changes
    assert rig.deliver(frame) == []
    assert rig.handled == [] and not rig.v.st.armed
    assert rig.gate.snapshot() == before
    reason = {"wrong_key": Refusal.BAD_SIGNATURE, "unsigned": Refusal.UNSIGNED, "stale": Refusal.STALE}[case]
    assert rig.gate.stats.refused[reason] == 1


def test_replayed_bytes_are_refused():
    rig = required()
    g = Ground()
    arm = g.arm()
    assert acks(rig.deliver(arm))[0].result == M.MAV_RESULT_ACCEPTED
    assert acks(rig.deliver(g.arm(0.0)))[0].result == M.MAV_RESULT_ACCEPTED      # disarmed again
    snap = rig.gate.snapshot()
    # When the recorded arm is sent again, Then it is a replay: no ACK, still disarmed, no state change
    assert rig.deliver(arm) == [] and not rig.v.st.armed
    assert rig.gate.stats.refused[Refusal.REPLAY] == 1 and rig.gate.snapshot() == snap


def test_stale_boundary_is_60_s_behind_our_timestamp():
    rig = required()
    just_in = Ground(unix_s=T0_UNIX - STALE_TICKS / 1e5 + 0.01).arm()
    assert acks(rig.deliver(just_in))


def test_unsigned_heartbeat_accepted_under_required():
    rig = required()
    hb = Ground(key=None).frame(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    rig.deliver(hb)
    assert rig.handled == ["HEARTBEAT"] and rig.v.gcs_heartbeat_wall == 100.0


# ------------------------------------------------------------------------------------------ sign_only, off
def test_sign_only_accepts_unsigned_and_good_refuses_bad_signature():
    rig = Rig({"gcs": SigningPolicy.OFF, "api": SigningPolicy.SIGN_ONLY})
    assert acks(rig.deliver(Ground(key=None).arm()))[0].result == M.MAV_RESULT_ACCEPTED
    assert acks(rig.deliver(Ground().arm(0.0)))[0].result == M.MAV_RESULT_ACCEPTED
    assert rig.deliver(Ground(key=WRONG).arm()) == [] and not rig.v.st.armed
    assert rig.gate.stats.refused[Refusal.BAD_SIGNATURE] == 1


def test_off_accepts_wrongly_signed_input_and_sends_unsigned():
    rig = Rig({"gcs": SigningPolicy.OFF, "api": SigningPolicy.REQUIRED})
    out = rig.deliver(Ground(key=WRONG).arm(), link="gcs")
    assert out and all(f[2] & M.MAVLINK_IFLAG_SIGNED == 0 for f in out) and rig.v.st.armed
    assert acks(out, key=None)[0].result == M.MAV_RESULT_ACCEPTED


# ------------------------------------------------------------------------------------------ SETUP_SIGNING
def test_setup_signing_signed_with_the_current_key_sets_a_new_key():
    rig = required()
    new = key_from_passphrase("new")
    assert rig.deliver(Ground().setup(new)) == [] and rig.handled == []      # never handed to the vehicle
    assert rig.gate.key == new and rig.gate.key_changed
    assert rig.gate.report(0.0) == ["Signing: SETUP_SIGNING key set"]
    assert rig.deliver(Ground().arm()) == []                                  # the old key is refused now
    later = Ground(key=new, unix_s=T0_UNIX + 1.0)          # a new timestamp: same stream as the setup frame
    assert acks(rig.deliver(later.arm()), key=new)[0].result == M.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("case", ["armed", "unsigned_sign_only", "policy_off", "other_vehicle"])
def test_setup_signing_denied(case):
    pol = {"gcs": SigningPolicy.OFF, "api": SigningPolicy.SIGN_ONLY if case == "unsigned_sign_only"
           else SigningPolicy.REQUIRED}
    rig = Rig(pol)
    link = "gcs" if case == "policy_off" else "api"
    g = Ground(key=None) if case in ("unsigned_sign_only", "policy_off") else Ground()
    if case == "armed":
        rig.deliver(g.arm())
        assert rig.v.st.armed
    rig.deliver(g.setup(WRONG, target=9 if case == "other_vehicle" else 1), link=link)
    assert rig.gate.key == KEY and not rig.gate.key_changed
    assert rig.gate.stats.refused[Refusal.SETUP_DENIED] == 1


def test_zero_key_turns_signing_off_and_a_loopback_peer_may_set_a_key_again():
    rig = required()
    rig.deliver(Ground().setup(bytes(32)))
    assert rig.gate.key is None
    # Then unsigned commands are accepted and our frames go out unsigned
    out = rig.deliver(Ground(key=None).arm())
    assert out and all(f[2] & M.MAVLINK_IFLAG_SIGNED == 0 for f in out) and rig.v.st.armed
    rig.deliver(Ground(key=None).arm(0.0))
    # With no key: an unsigned SETUP_SIGNING from a remote address is denied, from loopback accepted
    rig.deliver(Ground(key=None).setup(KEY), addr=REMOTE)
    assert rig.gate.key is None
    rig.deliver(Ground(key=None).setup(KEY), addr=LOOP)
    assert rig.gate.key == KEY


# ------------------------------------------------------------------------------------------ report, restart
def test_refusals_reported_in_one_rate_limited_statustext():
    rig = required()
    for _ in range(10):
        rig.deliver(Ground(key=None).arm())
    arm = Ground().arm()
    rig.deliver(arm)
    rig.deliver(arm)
    rig.deliver(arm)
    assert rig.gate.report(50.0) == ["Signing: refused 12 frames (unsigned 10, replay 2)"]
    rig.deliver(Ground(key=None).arm())
    assert rig.gate.report(55.0) == []                      # within 10 s: held back
    assert rig.gate.report(60.0) == ["Signing: refused 1 frame (unsigned 1)"]


def test_timestamps_survive_a_restart():
    rig = required()
    g = Ground()
    arm = g.arm()
    out = rig.deliver(arm)
    last_out = rig.gate.timestamp
    state = json.loads(json.dumps(rig.gate.snapshot()))
    # Given a restarted gate with the persisted state and a clock that went back 30 s
    gate2 = SigningGate({"api": SigningPolicy.REQUIRED}, KEY, sysid=1)
    gate2.restore(state)
    (msg,) = Parser().feed(arm)
    earlier = signing_timestamp(T0_UNIX - 30.0)
    # Then the recorded frame is still a replay, and our next timestamp is newer than the last one sent
    assert not gate2.admit("api", msg, earlier)
    assert gate2.stats.refused[Refusal.REPLAY] == 1
    gate2.sign("api", Codec(1, 1).pack("heartbeat", 13, 12, 0, 0, 3), earlier)
    assert gate2.timestamp > last_out and out


# ------------------------------------------------------------------------------------------ shell side
def _args(**kw):
    base = dict(signing="", signing_key=None, signing_passphrase=None, signing_state=None)
    base.update(kw)
    return SimpleNamespace(**base)


def test_key_file_must_be_0600(tmp_path):
    p = tmp_path / "key"
    p.write_text(KEY.hex() + "\n")
    os.chmod(p, 0o644)
    with pytest.raises(SigningConfigError, match=r"mode 0644, must be 0600"):
        read_key_file(str(p))
    os.chmod(p, 0o600)
    assert read_key_file(str(p)) == KEY


def test_cli_config_errors_and_defaults(tmp_path):
    with pytest.raises(SigningConfigError, match="needs a key"):
        signing_config_from_args(_args(signing="api=required"), 0, None)
    with pytest.raises(SigningConfigError, match="--signing"):
        signing_config_from_args(_args(signing="api=often", signing_passphrase="x"), 0, None)
    assert signing_config_from_args(_args(), 0, None) is None
    cfg = signing_config_from_args(_args(signing="api=required", signing_passphrase="X"), 4, str(tmp_path))
    assert cfg.key == hashlib.sha256(b"X").digest() and cfg.state_path == str(tmp_path / "signing-4.json")


def test_service_persists_timestamps_and_setup_key(tmp_path):
    path = str(tmp_path / "state.json")
    cfg = SigningConfig({"gcs": SigningPolicy.OFF, "api": SigningPolicy.REQUIRED}, KEY, path)
    svc = SigningService(cfg, sysid=1)
    g = Ground(unix_s=__import__("time").time())
    (setup,) = Parser().feed(g.setup(WRONG))
    assert not svc.admit("api", LOOP, setup, armed=False)       # SETUP_SIGNING: consumed, key changed
    assert svc.poll(0.0) == [(5, "Signing: SETUP_SIGNING key set")]
    assert os.stat(path).st_mode & 0o777 == 0o600
    svc.close()
    # After a restart with the same command-line key, the SETUP_SIGNING key and the timestamps are back
    svc2 = SigningService(cfg, sysid=1)
    assert svc2.gate.key == WRONG and svc2.gate.timestamp >= svc.gate.timestamp
    assert not svc2.admit("api", LOOP, Parser().feed(g.setup(WRONG))[0], armed=False)   # old key: refused
    # A different command-line key wins over the stored one
    svc3 = SigningService(SigningConfig(cfg.policies, key_from_passphrase("other"), path), sysid=1)
    assert svc3.gate.key == key_from_passphrase("other")
    assert SetupResult.KEY_SET.value == "key set"
