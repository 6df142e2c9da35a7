"""The flight stack's end of a free-running HITL link (``python -m autopilot --simulator serial:... | udp:...``).

Our flight stack as the flight controller of a HITL simulator (``python -m sitl --hitl``, or any simulator
serving PX4's HITL link), as a PX4 board with ``SYS_HITL=1`` is:

* **Its own clock.**  The flight stack runs on this process's wall clock (``time.monotonic``, us since start),
  as PX4 on a board runs on its own hrt clock; there is no lockstep and HIL_ACTUATOR_CONTROLS go out without the
  lockstep flag.  One flight-stack step per received ``HIL_SENSOR``.  A sample is stamped with the wall time it
  would have arrived without transport batching: ``t = time_usec + offset``, ``offset`` the lower envelope of
  ``receipt - time_usec`` (it rises by at most ``OFFSET_RISE`` per second of sample time, and jumps when the
  simulator's clock jumps by more than ``RESYNC_S``); so serial buffering does not squeeze 4 ms IMU periods
  to zero, and every stamp is on (or just before) our own clock.  HIL_GPS times of validity map the same way.
* **Speaks first**: a HEARTBEAT every ``HEARTBEAT_S`` on the link (a UDP simulator learns our address from it).
* **Link loss**: no message for ``LINK_TIMEOUT_S`` -> one line ``simulator link lost``; the flight stack is not
  stepped while no sensor data arrives (as a board without sensors: its estimator times out); a serial port
  that fails is closed and re-opened every ``REOPEN_S``.  Messages again -> one line ``simulator link back``.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.codec import Parser
from autopilot.shell.hil_transport import REOPEN_S, LinkDown, LinkSpec, LinkWatch, open_link

M = mavlink
HEARTBEAT_S = 1.0
LINK_TIMEOUT_S = 0.3
OFFSET_RISE = 0.002          # the clock-offset envelope may rise by this many s per s (clock drift, lag)
RESYNC_S = 0.5               # a sample this much later than the envelope predicts: the simulator clock jumped


class SampleClock:
    """Stamps simulator samples on our own clock (pure: times in, stamps out).

    Notes
    -----
    ``offset`` is the lower envelope of ``receipt_us - sim_us``: the least-delayed sample defines it, later
    samples delayed by buffering are stamped ``sim_us + offset`` (their true spacing).  The envelope rises by at
    most ``OFFSET_RISE`` per second (a simulator that re-anchors after a lag, clock drift) and resynchronises
    when a sample arrives more than ``RESYNC_S`` late or its time goes back.
    """

    def __init__(self):
        self.offset_us = None
        self.last_sim_us = None
        self.last_t_us = 0

    def stamp(self, sim_us: int, receipt_us: int) -> int:
        """Our clock's time for a sample taken at simulator time ``sim_us`` and received at ``receipt_us``.

        Parameters
        ----------
        sim_us : int
            The sample's ``time_usec`` (simulator clock), us.
        receipt_us : int
            Our wall clock at receipt, us.

        Returns
        -------
        int
            Strictly increasing stamp, us: at most ``receipt_us`` (plus the 1 us steps that keep stamps
            strictly increasing).
        """
        raw = receipt_us - sim_us
        if self.offset_us is None or self.last_sim_us is None or sim_us < self.last_sim_us \
                or raw - self.offset_us > RESYNC_S * 1e6:
            self.offset_us = raw
        else:
            rise = int((sim_us - self.last_sim_us) * OFFSET_RISE)
            self.offset_us = min(self.offset_us + rise, raw)
        self.last_sim_us = sim_us
        t = max(sim_us + self.offset_us, self.last_t_us + 1)
        self.last_t_us = t
        return t

    def to_local(self, sim_us: int, default_us: int) -> int:
        """A simulator time (e.g. a GPS time of validity) on our clock; ``default_us`` before the first sample."""
        return default_us if self.offset_us is None else int(sim_us + self.offset_us)


class FreeRunningLink:
    """The serial / UDP link to a HITL simulator: open, re-open, read, write, heartbeat, liveness.

    Parameters
    ----------
    spec : LinkSpec
        ``serial:PATH:BAUD`` or ``udp:HOST:PORT`` (the simulator's address).
    codec : autopilot.mavlink.codec.Codec
        Frames our messages (heartbeats).
    log : callable
        One-line log function.
    """

    def __init__(self, spec: LinkSpec, codec, log):
        self.spec = spec
        self.codec = codec
        self.log = log
        self.link = open_link(spec, server=False)
        self.parser = Parser(stream=True)
        self.watch = LinkWatch(LINK_TIMEOUT_S)
        self.clock = SampleClock()
        self._next_open = 0.0
        self._next_heartbeat = 0.0
        self._open_logged = False
        self.lost_count = 0

    def describe(self) -> str:
        """The link URL."""
        return self.spec.describe()

    def fileno(self) -> int | None:
        """The descriptor to ``select`` on, None while closed."""
        return self.link.fileno()

    def open(self) -> None:
        """Open now (start-up); a failure is raised.

        Raises
        ------
        LinkDown
            The port cannot be opened (message names it).
        """
        self.link.open()
        self.log(f"simulator link {self.describe()} open (free-running, own clock)")

    def _failed(self, err: LinkDown, wall: float) -> None:
        self.link.close()
        self._next_open = wall + REOPEN_S
        if self.watch.up:
            self.watch.up = False
            self.lost_count += 1
            self.log(f"simulator link lost ({err}); re-opening")

    def service(self, wall: float, heartbeat_msg) -> None:
        """Re-open a failed port, send the periodic HEARTBEAT, report a silent link (once).

        Parameters
        ----------
        wall : float
            ``time.monotonic()``, s.
        heartbeat_msg : pymavlink message
            The HEARTBEAT to send every ``HEARTBEAT_S``.
        """
        if not self.link.is_open and wall >= self._next_open:
            self._next_open = wall + REOPEN_S
            try:
                self.link.open()
                self.parser = Parser(stream=True)
                self.log(f"simulator link {self.describe()} re-opened")
            except LinkDown:
                pass
        if wall >= self._next_heartbeat:
            self._next_heartbeat = wall + HEARTBEAT_S
            self.send(self.codec.encode(heartbeat_msg), wall)
        if self.watch.check(wall):
            self.lost_count += 1
            self.log(f"simulator link lost (no message for {LINK_TIMEOUT_S:g} s); flight stack waits for sensor data")

    def read(self, wall: float) -> list:
        """The messages that arrived (liveness updated, ``simulator link back`` reported)."""
        try:
            data = self.link.read()
        except LinkDown as e:
            self._failed(e, wall)
            return []
        msgs = self.parser.feed(data) if data else []
        if msgs and self.watch.on_rx(wall):
            self.log("simulator link back" if self.lost_count else "simulator is talking")
        return msgs

    def send(self, frame: bytes, wall: float) -> None:
        """Write one encoded frame (dropped while the link is closed)."""
        try:
            self.link.write(frame)
        except LinkDown as e:
            self._failed(e, wall)

    def close(self) -> None:
        """Close the link."""
        self.link.close()
