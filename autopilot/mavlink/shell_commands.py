"""The MAVLink shell's commands: a small nsh with the PX4 commands users type first (pure).

:class:`NshCommands` runs one command line against the vehicle's MAVLink side (its ``host``) and returns
the text PX4 would print, the messages the command causes (a ``param set`` broadcasts PARAM_VALUE, as
PX4 announces a changed parameter) and, for ``listener TOPIC N`` with N > 1, a job that prints the next
messages as new statuses arrive.  Commands (PX4's syntax and output format):

* ``help`` / ``?``; ``echo ...``;
* ``ver all|hw|git|sw|os``: HW arch, PX4 version (from AUTOPILOT_VERSION's ``flight_sw_version``), OS;
* ``param show [-c] [PATTERN]`` (``*`` wildcards, case-insensitive), ``param get NAME``,
  ``param set NAME VALUE``;
* ``commander status|arm [-f]|disarm [-f]|takeoff|land|rtl|mode <px4 mode name>``: typed commands through
  ``host.command`` (the flight stack's boundary), results printed as PX4 log lines;
* ``listener TOPIC [N]`` or ``listener TOPIC -n N`` (:mod:`autopilot.mavlink.shell_listener`);
* ``ekf2 status`` / ``ekf status``: estimator flags, innovation test ratios, accuracies;
* anything else: ``nsh: NAME: command not found``.
"""
from __future__ import annotations

import fnmatch
import platform
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as M

from autopilot.mav_enums import MavResult
from autopilot.mavlink.shell_listener import TOPICS, format_topic
from autopilot.mavlink.telemetry import FLIGHT_SW_VERSION
from autopilot.modes.mode_table import Mode, display_name
from autopilot.params import INT32, ParamError
from autopilot.stack_io import Arm, Disarm, Land, ReturnToLaunch, SetMode, Takeoff

#: ``commander mode`` names (PX4's) -> Mode
PX4_MODE_NAMES = {
    "manual": Mode.MANUAL, "acro": Mode.ACRO, "offboard": Mode.OFFBOARD, "stabilized": Mode.STABILIZED,
    "altctl": Mode.ALTCTL, "posctl": Mode.POSCTL, "auto:mission": Mode.MISSION, "auto:loiter": Mode.HOLD,
    "auto:rtl": Mode.RTL, "auto:takeoff": Mode.TAKEOFF, "auto:land": Mode.LAND, "auto:precland": Mode.PRECLAND,
}
#: most messages ``listener TOPIC N`` prints
LISTENER_MAX = 100

_BUILTINS = ("commander", "ekf2", "listener", "param", "ver")
_COMMANDER_USAGE = (
    "\n### Description\nThe commander module contains the state machine for mode switching and failsafe behavior.\n\n"
    "Usage: commander <command> [arguments...]\n Commands:\n"
    "   status        Print the arming state, the mode and the failsafe state\n"
    "   arm           [-f] Force arming (do not run preflight checks)\n"
    "   disarm        [-f] Force disarming (disarm in air)\n"
    "   takeoff       Take off (switch to takeoff mode and arm)\n"
    "   land          Land\n"
    "   rtl           Return to launch\n"
    "   mode          Change flight mode\n"
    "                 " + "|".join(PX4_MODE_NAMES) + "\n")
_PARAM_USAGE = ("Usage: param <command> [arguments...]\n Commands:\n"
                "   show          [-c] [<filter>] Show parameter values (wildcard '*' allowed, e.g. MPC_*)\n"
                "   get           <param_name> Print the value of a parameter\n"
                "   set           <param_name> <value> Set the value of a parameter\n")
_LISTENER_USAGE = ("Usage: listener <topic_name> [<num_msgs>] [-n <num_msgs>]\n Topics: "
                   + ", ".join(TOPICS) + "\n")
_VER_USAGE = "Usage: ver {hw|git|sw|os|all}\n"


@dataclass
class ListenerJob:
    """``listener TOPIC N``: the messages still to print, one per new flight status.

    Attributes
    ----------
    topic : str
        The topic (a key of :data:`autopilot.mavlink.shell_listener.TOPICS`).
    remaining : int
        Messages still to print.
    last_t_us : int
        Vehicle time of the status printed last, us (the next one must be newer).
    """
    topic: str
    remaining: int
    last_t_us: int


@dataclass
class CommandOutput:
    """What one command line produced.

    Attributes
    ----------
    text : str
        Console output (lines ending in ``\\n``).
    outs : list of Out
        Messages the command causes (PARAM_VALUE broadcasts).
    job : ListenerJob or None
        A listener still printing (the prompt comes when it ends).
    """
    text: str = ""
    outs: list = field(default_factory=list)
    job: ListenerJob | None = None


class NshCommands:
    """The shell's command interpreter over the vehicle's MAVLink side.

    Parameters
    ----------
    host : MavlinkVehicle
        Read through ``st`` (FlightStatus), ``params`` (ParamStore), ``sysid``, ``compid``, ``mav_type``;
        acts through ``command(cmd, t_us) -> (MAV_RESULT, text)`` and ``param_server.value_out(name)``.
    """

    def __init__(self, host):
        self.host = host

    def run(self, line: str, t_us: int) -> CommandOutput:
        """Run one command line.

        Parameters
        ----------
        line : str
            The line as typed (without its line ending).
        t_us : int
            Vehicle time now, us.

        Returns
        -------
        CommandOutput
            The text, messages and listener job it produced.
        """
        args = line.split()
        if not args:
            return CommandOutput()
        name, rest = args[0], args[1:]
        fn = {"help": self._help, "?": self._help, "echo": lambda a, t: CommandOutput(" ".join(a) + "\n"),
              "ver": self._ver, "param": self._param, "commander": self._commander, "listener": self._listener,
              "ekf2": self._ekf2, "ekf": self._ekf2}.get(name)
        if fn is None:
            return CommandOutput(f"nsh: {name}: command not found\n")
        return fn(rest, t_us)

    # ------------------------------------------------------------------ help, ver
    def _help(self, args, t_us) -> CommandOutput:
        if args:
            usage = {"commander": _COMMANDER_USAGE, "param": _PARAM_USAGE, "listener": _LISTENER_USAGE,
                     "ver": _VER_USAGE, "ekf2": "Usage: ekf2 status\n"}.get(args[0])
            if usage is not None:
                return CommandOutput(usage)
        return CommandOutput("help usage:  help [-v] [<cmd>]\n\n  ?         echo      help\n\nBuiltin Apps:\n"
                             + "  " + "".join(f"{b:<12}" for b in _BUILTINS).rstrip() + "\n")

    def _ver(self, args, t_us) -> CommandOutput:
        if not args or args[0] not in ("hw", "git", "sw", "os", "all"):
            return CommandOutput(_VER_USAGE)
        v = FLIGHT_SW_VERSION
        major, minor, patch, typ = (v >> 24) & 0xFF, (v >> 16) & 0xFF, (v >> 8) & 0xFF, v & 0xFF
        fw = f"Release {major}.{minor}.{patch}" if typ == 255 else f"{major}.{minor}.{patch} {typ:x}"
        rel = platform.release()
        nums = [int(p) if p.isdigit() else 0 for p in rel.split("-")[0].split(".")[:3]] + [0, 0, 0]
        os_ver = (nums[0] << 24) | (nums[1] << 16) | (nums[2] << 8) | 255
        lines = {"hw": ["HW arch: PX4_SITL"],
                 "git": ["PX4 git-hash: 0000000000000000000000000000000000000000",
                         f"PX4 version: {fw} ({v})", "PX4 git-branch: hexa-sitl"],
                 "os": [f"OS: {platform.system()}", f"OS version: Release {'.'.join(map(str, nums[:3]))} ({os_ver})"]}
        lines["sw"] = lines["git"]
        if args[0] == "all":
            out = lines["hw"] + lines["git"] + lines["os"] + [
                "Build variant: hexa-sitl (Python flight stack, PX4-compatible MAVLink)",
                f"Toolchain: CPython, {platform.python_version()}", "MCU: UNKNOWN"]
        else:
            out = lines[args[0]]
        return CommandOutput("".join(s + "\n" for s in out))

    # ------------------------------------------------------------------ param
    def _param(self, args, t_us) -> CommandOutput:
        if args and args[0] == "show":
            return self._param_show(args[1:])
        if len(args) == 2 and args[0] == "get":
            p = self.host.params
            name = args[1].upper()
            if name not in p:
                return CommandOutput(f"ERROR [param] Parameter {args[1]} not found.\n")
            return CommandOutput(self._fmt(name, p[name]) + "\n")
        if len(args) == 3 and args[0] == "set":
            return self._param_set(args[1].upper(), args[2])
        return CommandOutput(_PARAM_USAGE)

    def _fmt(self, name: str, value) -> str:
        return f"{value:d}" if self.host.params.definition(name).type == INT32 else f"{value:.4f}"

    def _param_show(self, args) -> CommandOutput:
        p = self.host.params
        only_changed = "-c" in args
        pats = [a for a in args if not a.startswith("-")]
        pat = pats[0].upper() if pats else "*"
        lines = ["Symbols: x = used, + = saved, * = unsaved"]
        for name, value in p.items():
            if not fnmatch.fnmatchcase(name, pat):
                continue
            changed = value != p.definition(name).default
            if only_changed and not changed:
                continue
            i = p.index(name)
            lines.append(f"x {'*' if changed else ' '} {name} [{i},{i}] : {self._fmt(name, value)}")
        lines.append(f"\n {len(p)}/{len(p)} parameters used.")
        return CommandOutput("".join(s + "\n" for s in lines))

    def _param_set(self, name: str, text: str) -> CommandOutput:
        p = self.host.params
        if name not in p:
            return CommandOutput(f"ERROR [param] Parameter {name} not found.\n")
        try:
            value = float(text)
        except ValueError:
            return CommandOutput(f"ERROR [param] {name}: {text!r} is not a number\n")
        old = p[name]
        try:
            new = p.set(name, value)
        except ParamError as e:
            return CommandOutput(f"ERROR [param] {e}\n")
        return CommandOutput(f"{name}: curr: {self._fmt(name, old)} -> new: {self._fmt(name, new)}\n",
                             [self.host.param_server.value_out(name)])

    # ------------------------------------------------------------------ commander
    def _commander(self, args, t_us) -> CommandOutput:
        if not args:
            return CommandOutput(_COMMANDER_USAGE)
        sub, rest = args[0], args[1:]
        force = "-f" in rest
        if sub == "status":
            return CommandOutput(self._commander_status())
        if sub == "mode":
            mode = PX4_MODE_NAMES.get(rest[0]) if rest else None
            if mode is None:
                return CommandOutput(f"ERROR [commander] argument {rest[0] if rest else ''} unsupported.\n"
                                     + _COMMANDER_USAGE)
            return CommandOutput(self._do(SetMode(mode), f"mode {rest[0]}", t_us))
        if sub == "takeoff":     # PX4: switch to takeoff mode and arm
            text = self._do(Takeoff(), "takeoff", t_us)
            if self.host.st.armed or "denied" in text:
                return CommandOutput(text)
            return CommandOutput(text + self._do(Arm(), "arm", t_us))
        cmd = {"arm": Arm(force), "disarm": Disarm(force, "commander disarm"), "land": Land(),
               "rtl": ReturnToLaunch()}.get(sub)
        if cmd is None:
            return CommandOutput(f"ERROR [commander] argument {sub} unsupported.\n" + _COMMANDER_USAGE)
        return CommandOutput(self._do(cmd, sub, t_us))

    def _do(self, cmd, what: str, t_us: int) -> str:
        result, text = self.host.command(cmd, t_us)
        if result == MavResult.ACCEPTED:
            return f"INFO  [commander] {what}: {text or 'accepted'}\n"
        try:
            name = MavResult(result).name
        except ValueError:
            name = str(result)
        return f"ERROR [commander] {what} denied ({name}){': ' + text if text else ''}\n"

    def _commander_status(self) -> str:
        st = self.host.st
        fs = st.failsafe
        lines = ["Armed" if st.armed else "Disarmed",
                 f"navigation mode: {display_name(st.mode)}",
                 f"user intended navigation mode: {display_name(st.mode)}",
                 f"in failsafe: {('yes (' + getattr(fs, 'name', str(fs)) + ')') if fs else 'no'}",
                 f"landed: {'yes' if st.landed else 'no'}",
                 f"preflight checks: {'pass' if st.prearm_ok else 'fail: ' + st.prearm_reason}",
                 f"battery: {st.battery.voltage_v:.2f} V, {st.battery.current_a:.2f} A, "
                 f"{st.battery.remaining * 100:.0f} %, warning {st.battery_warning}",
                 f"home: {'set' if st.home is not None else 'not set'}"]
        return "".join(f"INFO  [commander] {s}\n" for s in lines)

    # ------------------------------------------------------------------ listener, ekf2
    def _listener(self, args, t_us) -> CommandOutput:
        if not args:
            return CommandOutput(_LISTENER_USAGE)
        topic, rest, n = args[0], args[1:], 1
        try:
            if "-n" in rest:
                n = int(rest[rest.index("-n") + 1])
            elif rest and rest[0].isdigit():
                n = int(rest[0])
        except (ValueError, IndexError):
            return CommandOutput(_LISTENER_USAGE)
        if topic not in TOPICS:
            return CommandOutput(f"Topic {topic} did not match any known topics\n")
        st = self.host.st
        body = format_topic(topic, st, t_us, (self.host.sysid, self.host.compid, self.host.mav_type))
        if body is None:
            return CommandOutput(f"\nTOPIC: {topic}\nnever published\n")
        n = max(1, min(n, LISTENER_MAX))
        job = ListenerJob(topic, n - 1, st.t_us) if n > 1 else None
        return CommandOutput(f"\nTOPIC: {topic}\n" + body, job=job)

    def listener_next(self, job: ListenerJob, t_us: int) -> str | None:
        """The next message of a running ``listener TOPIC N`` if a newer status has arrived.

        Parameters
        ----------
        job : ListenerJob
            The running job (``remaining`` and ``last_t_us`` are updated).
        t_us : int
            Vehicle time now, us.

        Returns
        -------
        str or None
            The message text, or None when the status is not newer than the last one printed.
        """
        st = self.host.st
        if st.t_us <= job.last_t_us:
            return None
        job.last_t_us = st.t_us
        job.remaining -= 1
        return format_topic(job.topic, st, t_us, (self.host.sysid, self.host.compid, self.host.mav_type)) or ""

    def _ekf2(self, args, t_us) -> CommandOutput:
        if args[:1] != ["status"]:
            return CommandOutput("Usage: ekf2 status\n")
        st = self.host.st
        e = st.estimator
        if e is None:
            return CommandOutput("WARN  [ekf2] not running: the flight stack flies on ground truth\n")
        flag_names = {v: en.name[len("ESTIMATOR_"):].lower() for v, en in M.enums["ESTIMATOR_STATUS_FLAGS"].items()
                      if en.name.startswith("ESTIMATOR_") and not en.name.endswith("ENUM_END")}
        names = [n for v, n in sorted(flag_names.items()) if v & e.flags]
        src = "external localizer" if st.estimator_source == 2 else "onboard EKF"
        lines = [f"ekf2:0 estimator: {src}",
                 f"ekf2:0 attitude: {int(e.attitude_valid)}, local position: {int(e.local_position_valid)}, "
                 f"global position: {int(e.global_position_valid)}",
                 f"ekf2:0 converged: {'yes' if e.converged else 'no'}, diverged: {'yes' if e.diverged else 'no'}",
                 f"ekf2:0 solution status: 0x{e.flags:04x} ({', '.join(names) or 'none'})",
                 f"ekf2:0 test ratios: vel {e.vel_ratio:.3f}, pos {e.pos_horiz_ratio:.3f}, "
                 f"hgt {e.pos_vert_ratio:.3f}, mag {e.mag_ratio:.3f}",
                 f"ekf2:0 accuracy: horizontal {e.pos_horiz_accuracy_m:.3f} m, vertical {e.pos_vert_accuracy_m:.3f} m",
                 f"ekf2:0 GNSS fixes rejected: {e.gps_rejected_count}, bad sensor samples: {e.bad_samples}"]
        if st.variance is not None:
            v = st.variance
            lines.append("ekf2:0 variance pos NED [m^2]: " + ", ".join(f"{x:.4f}" for x in v.pos_ned_m2)
                         + "; vel NED [m^2/s^2]: " + ", ".join(f"{x:.4f}" for x in v.vel_ned_m2_s2))
        return CommandOutput("".join(f"INFO  [ekf2] {s}\n" for s in lines))
