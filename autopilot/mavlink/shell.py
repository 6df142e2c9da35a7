"""The MAVLink shell (SERIAL_CONTROL, device SERIAL_CONTROL_DEV_SHELL), sans-I/O, as PX4 serves it.

QGroundControl's MAVLink Console, MAVProxy's ``nsh`` module and PX4's ``Tools/mavlink_shell.py``
(pymavlink) type into the vehicle's shell with SERIAL_CONTROL messages and read its output from
SERIAL_CONTROL replies.  PX4's behaviour (``MavlinkReceiver::handle_message_serial_control``,
``MavlinkShell``, the shell-output check in ``Mavlink::task_main``), kept here:

* only ``device`` 10 (SHELL) is served; messages with the REPLY flag (another vehicle's output) and
  messages addressed to another system (``target_system`` not 0 and not ours) are ignored;
* the first message with the RESPOND flag starts a shell on that link (one shell per link, as PX4 runs
  one per MAVLink instance): it prints the NuttShell banner and the ``nsh> `` prompt;
* the message's ``count`` bytes of ``data`` (at most 70) are typed into the shell; a message *without*
  RESPOND closes the shell (PX4: "if no response requested, assume the shell is no longer used") after
  its bytes were typed; EXCLUSIVE, BLOCKING and the timeout are ignored (PX4 ignores them too) and
  MULTI is accepted (output is pushed regardless, as PX4 does, so clients that never poll with empty
  messages, like ``mavlink_shell.py``, see it);
* output goes back as SERIAL_CONTROL with flags REPLY, device 10, up to 70 bytes each, to the peer that
  typed last: the answer to a message at once (up to :data:`BURST_MSGS` messages), the rest on the
  following :meth:`MavlinkShell.poll` calls (:data:`BURST_MSGS` per call);
* line editing as NuttX's readline does it: printable characters are echoed; CR, LF or CR LF end the
  line (echoed as ``\\n``); backspace (0x08) and DEL (0x7f) remove the last character (echoed as
  ``\\b`` + erase-to-end-of-line); Ctrl-C drops the line or stops a running ``listener``; escape
  sequences (arrow keys) are skipped; other control characters are ignored.

Bounds: a line holds at most :data:`LINE_MAX` bytes (more are dropped, not echoed); pending output at
most :data:`OUTPUT_MAX` bytes (more are dropped and counted in ``output_dropped``).  The commands are
in :mod:`autopilot.mavlink.shell_commands`.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.outbox import Out
from autopilot.mavlink.shell_commands import NshCommands

SERIAL_CONTROL_DEV_SHELL = M.SERIAL_CONTROL_DEV_SHELL           # 10
FLAG_REPLY = M.SERIAL_CONTROL_FLAG_REPLY                        # 1
FLAG_RESPOND = M.SERIAL_CONTROL_FLAG_RESPOND                    # 2
DATA_MAX = 70
LINE_MAX = 256
OUTPUT_MAX = 65536
BURST_MSGS = 16
PROMPT = b"nsh> "
BANNER = b"\nNuttShell (NSH) NuttX-11.0.0\n"
_ERASE_LAST = b"\b\x1b[K"


class ShellSession:
    """One shell: the line being typed, the pending output, a running listener.

    Parameters
    ----------
    commands : NshCommands
        The command interpreter.
    peer : hashable
        Where the output goes (the peer that typed last).
    """

    def __init__(self, commands: NshCommands, peer):
        self.commands = commands
        self.peer = peer
        self.line = bytearray()
        self.output = bytearray()
        self.output_dropped = 0
        self.job = None
        self._after_cr = False
        self._esc = 0
        self._emit(BANNER + PROMPT)

    def _emit(self, data: bytes) -> None:
        room = OUTPUT_MAX - len(self.output)
        self.output += data[:max(0, room)]
        self.output_dropped += max(0, len(data) - room)

    def feed(self, data: bytes, t_us: int) -> list[Out]:
        """Type bytes into the shell (echo, line editing, commands run at each line end).

        Parameters
        ----------
        data : bytes
            What the user typed (one SERIAL_CONTROL payload).
        t_us : int
            Vehicle time now, us.

        Returns
        -------
        list of Out
            Messages the commands caused (PARAM_VALUE broadcasts); the console output is queued.
        """
        outs: list[Out] = []
        for b in data:
            cr, self._after_cr = self._after_cr, False
            if self._esc == 1:                  # after ESC: CSI / SS3 continue, anything else ends it
                self._esc = 2 if b in (0x5B, 0x4F) else 0
                continue
            if self._esc == 2:                  # CSI parameters until the final byte 0x40..0x7e
                self._esc = 0 if 0x40 <= b <= 0x7E else 2
                continue
            if b == 0x03:                       # Ctrl-C
                self.line.clear()
                self.job = None
                self._emit(b"^C\n" + PROMPT)
            elif self.job is not None:
                continue                        # a running listener owns the console
            elif b == 0x1B:
                self._esc = 1
            elif b in (0x0D, 0x0A):
                self._after_cr = b == 0x0D
                if b == 0x0A and cr:
                    continue                    # CR LF: one line end
                outs += self._run_line(t_us)
            elif b in (0x08, 0x7F):
                if self.line:
                    del self.line[-1]
                    self._emit(_ERASE_LAST)
            elif b >= 0x20 and len(self.line) < LINE_MAX:
                self.line.append(b)
                self._emit(bytes((b,)))
        return outs

    def _run_line(self, t_us: int) -> list[Out]:
        text = self.line.decode("utf-8", "replace")
        self.line.clear()
        self._emit(b"\n")
        res = self.commands.run(text, t_us)
        self._emit(res.text.encode("utf-8", "replace"))
        self.job = res.job
        if self.job is None:
            self._emit(PROMPT)
        return res.outs

    def tick(self, t_us: int) -> None:
        """Let a running ``listener TOPIC N`` print its next message (when a newer status is there).

        Parameters
        ----------
        t_us : int
            Vehicle time now, us.
        """
        if self.job is None:
            return
        text = self.commands.listener_next(self.job, t_us)
        if text is not None:
            self._emit(text.encode("utf-8"))
        if self.job.remaining <= 0:
            self.job = None
            self._emit(PROMPT)

    def take(self, max_msgs: int) -> list[Out]:
        """Pending output as SERIAL_CONTROL replies (at most ``max_msgs``, 70 bytes each).

        Parameters
        ----------
        max_msgs : int
            Most messages to return now.

        Returns
        -------
        list of Out
            SERIAL_CONTROL (flags REPLY, device SHELL) to :attr:`peer`.
        """
        outs = []
        while self.output and len(outs) < max_msgs:
            chunk = bytes(self.output[:DATA_MAX])
            del self.output[:DATA_MAX]
            data = list(chunk) + [0] * (DATA_MAX - len(chunk))
            msg = M.MAVLink_serial_control_message(SERIAL_CONTROL_DEV_SHELL, FLAG_REPLY, 0, 0, len(chunk), data)
            outs.append(Out(msg, self.peer))
        return outs


class MavlinkShell:
    """The SERIAL_CONTROL shell server: one :class:`ShellSession` per link.

    Parameters
    ----------
    host : MavlinkVehicle
        The vehicle's MAVLink side the commands act through (see :class:`NshCommands`).
    sysid : int
        Our system id (messages for another system are ignored).
    """

    def __init__(self, host, sysid: int = 1):
        self.commands = NshCommands(host)
        self.sysid = sysid
        self.sessions: dict[str, ShellSession] = {}

    def handle(self, msg, t_us: int, peer, link: str) -> list[Out]:
        """Take one SERIAL_CONTROL message.

        Parameters
        ----------
        msg : pymavlink message
            The decoded SERIAL_CONTROL.
        t_us : int
            Vehicle time of receipt, us.
        peer : hashable
            The sender (where the output goes).
        link : str
            The link it arrived on (one shell per link).

        Returns
        -------
        list of Out
            Output ready now (up to :data:`BURST_MSGS` replies) and PARAM_VALUE broadcasts.
        """
        if msg.device != SERIAL_CONTROL_DEV_SHELL or msg.flags & FLAG_REPLY:
            return []
        if getattr(msg, "target_system", 0) not in (0, self.sysid):     # MAVLink 2 extension (newer dialects)
            return []
        data = bytes(msg.data[:max(0, min(int(msg.count), DATA_MAX))])
        sess = self.sessions.get(link)
        if not msg.flags & FLAG_RESPOND:
            if sess is not None:
                sess.feed(data, t_us)
                del self.sessions[link]
            return []
        if sess is None:
            sess = self.sessions[link] = ShellSession(self.commands, peer)
        sess.peer = peer
        outs = sess.feed(data, t_us)
        return outs + sess.take(BURST_MSGS)

    def poll(self, t_us: int) -> list[Out]:
        """Running listeners and the output still pending (up to :data:`BURST_MSGS` replies per shell).

        Parameters
        ----------
        t_us : int
            Vehicle time now, us.

        Returns
        -------
        list of Out
            SERIAL_CONTROL replies.
        """
        outs: list[Out] = []
        for sess in self.sessions.values():
            sess.tick(t_us)
            outs += sess.take(BURST_MSGS)
        return outs
