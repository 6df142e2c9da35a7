"""The vehicle's signing state, sans-I/O: which received frames get in, outgoing signatures, SETUP_SIGNING.

:class:`SigningGate` sits between the parser and :class:`~autopilot.mavlink.vehicle_link.MavlinkVehicle`
(and between the codec and the sockets).  It holds one key for the vehicle (PX4 keeps one key file for
all its MAVLink instances), a :class:`~autopilot.mavlink.signing.SigningPolicy` per link, the replay
window per stream ``(link, sysid, compid, link_id)`` and the refusal counters.  Time is passed in as a
signing timestamp (``now_ts``, 10 us units since 2015-01-01) and, for the rate limit of the report,
wall seconds.  No clock, socket or file here: the shell persists :meth:`SigningGate.snapshot`.

Checks on a received signed frame, in this order (a frame that fails one changes no state):
signature (``bad_signature``), replay (timestamp not newer than the last accepted from its stream:
``replay``), staleness (more than 60 s behind our signing timestamp: ``stale``).  Then the stream's
timestamp is recorded and our signing timestamp becomes at least the frame's (MAVLink spec).

SETUP_SIGNING (our choice, after PX4's ``MavlinkSignControl::check_for_signing`` and v1.18 notes):

* never handed to the vehicle, acted on only while disarmed and only for our sysid (or 0);
* trusted only if the frame itself is correctly signed with the current key (it passed the checks
  above), or if there is no key yet and the sender is on loopback (our analogue of PX4's USB-only
  provisioning; PX4 v1.18's trust-on-first-use on any link is more permissive than we want);
* refused on a link whose policy is ``off`` (the operator did not enable signing there);
* an all-zero key turns signing off on every link (no key: everything accepted, nothing signed),
  as PX4 does, and is persisted; any other key replaces the key for every link and is persisted.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.signing import (STALE_TICKS, TIMESTAMP_MASK, UNSIGNED_ALLOWED, Refusal, SigningPolicy,
                                       is_signed_frame, is_zero_key, sign_frame, signature_fields,
                                       signature_valid)

LINK_IDS = {"gcs": 0, "api": 1}          # our link_id per link in outgoing signatures
MAX_STREAMS = 256                         # replay-window entries kept (oldest dropped first)
REPORT_INTERVAL_S = 10.0                  # at most one refusal report per 10 s of wall time
SETUP_SIGNING_ID = mavlink.MAVLINK_MSG_ID_SETUP_SIGNING


class SetupResult(Enum):
    """What a SETUP_SIGNING did."""
    KEY_SET = "key set"
    SIGNING_DISABLED = "signing disabled"
    DENIED_ARMED = "denied: armed"
    DENIED_UNTRUSTED = "denied: untrusted link"
    DENIED_POLICY_OFF = "denied: signing off on this link"
    DENIED_TARGET = "denied: not for us"


@dataclass
class SigningStats:
    """Counters since start.

    Attributes
    ----------
    refused : dict of Refusal to int
        Frames refused, per reason (all links).
    refused_per_link : dict of str to int
        Frames refused, per link.
    accepted_signed : int
        Correctly signed frames accepted.
    signed_out : int
        Frames we signed.
    """
    refused: dict = field(default_factory=lambda: {r: 0 for r in Refusal})
    refused_per_link: dict = field(default_factory=dict)
    accepted_signed: int = 0
    signed_out: int = 0


class SigningGate:
    """Per-vehicle MAVLink 2 signing: admission of received frames, outgoing signatures, SETUP_SIGNING.

    Parameters
    ----------
    policies : mapping of str to SigningPolicy
        Policy per link name (``"gcs"``, ``"api"``); links not named are ``OFF``.
    key : bytes or None
        The 32-byte key, or None (no key: every link behaves as ``OFF``).
    sysid : int
        Our MAVLink system id (SETUP_SIGNING must target it, or 0).

    Attributes
    ----------
    stats : SigningStats
        Counters since construction.
    key_changed : bool
        Set when SETUP_SIGNING changed the key; the shell persists it and clears the flag.
    dirty : bool
        Set when the persistable state (timestamps, streams, key) changed since the shell cleared it.
    """

    def __init__(self, policies, key: bytes | None, sysid: int):
        self.policies = dict(policies)
        self._key = None if key is None or is_zero_key(key) else bytes(key)
        self.sysid = sysid
        self._ts = 0                            # our signing timestamp: last used / max seen
        self._streams: dict[tuple, int] = {}    # (link, sysid, compid, link_id) -> last accepted timestamp
        self.stats = SigningStats()
        self._pending: dict = {}                # Refusal -> count not yet reported
        self._next_report_wall = -1e18
        self.key_changed = False
        self.dirty = False

    # ------------------------------------------------------------------ state
    @property
    def key(self) -> bytes | None:
        """The current key (None: signing off on every link)."""
        return self._key

    @property
    def timestamp(self) -> int:
        """Our signing timestamp (the last one we used or accepted), 10 us units since 2015-01-01."""
        return self._ts

    def active(self, link: str) -> bool:
        """True if ``link`` signs what it sends (policy not ``OFF`` and a key present).

        Parameters
        ----------
        link : str
            Link name ("gcs" or "api").
        """
        return self._key is not None and self.policies.get(link, SigningPolicy.OFF) is not SigningPolicy.OFF

    def snapshot(self) -> dict:
        """The persistable timestamps: ``{"out_ts": int, "streams": [[link, sysid, compid, link_id, ts], ...]}``.

        Returns
        -------
        dict
            JSON-ready; the key is not included (the shell stores it separately).
        """
        return {"out_ts": self._ts, "streams": [[*k, v] for k, v in self._streams.items()]}

    def restore(self, state: dict) -> None:
        """Take the timestamps of a :meth:`snapshot` (after a restart); malformed entries are skipped.

        Parameters
        ----------
        state : dict
            A snapshot, e.g. read back from the shell's state file.
        """
        try:
            self._ts = max(self._ts, int(state.get("out_ts", 0)) & TIMESTAMP_MASK)
        except (TypeError, ValueError):
            pass
        for item in state.get("streams", [])[-MAX_STREAMS:]:
            try:
                link, sysid, compid, link_id, ts = item
                self._streams[(str(link), int(sysid), int(compid), int(link_id))] = int(ts)
            except (TypeError, ValueError):
                continue

    # ------------------------------------------------------------------ receive
    def admit(self, link: str, msg, now_ts: int, *, peer_loopback: bool = False, armed: bool = False) -> bool:
        """Whether a received message may go on to the vehicle; SETUP_SIGNING is consumed here.

        Parameters
        ----------
        link : str
            The link it arrived on.
        msg : pymavlink.dialects.v20.common.MAVLink_message
            As the :class:`~autopilot.mavlink.codec.Parser` returned it (``get_msgbuf()`` is its frame).
        now_ts : int
            Our clock as a signing timestamp (10 us units since 2015-01-01).
        peer_loopback : bool
            The sender's address is a loopback address (SETUP_SIGNING trust without a key).
        armed : bool
            The vehicle is armed (SETUP_SIGNING refused).

        Returns
        -------
        bool
            True to hand the message to the vehicle; False if refused or consumed.
        """
        reason, verified = self.check(link, msg, now_ts)
        if reason is not None:
            self._refuse(link, reason)
            return False
        if msg.get_msgId() == SETUP_SIGNING_ID:
            self.setup_signing(link, msg, verified=verified, peer_loopback=peer_loopback, armed=armed, now_ts=now_ts)
            return False
        return True

    def check(self, link: str, msg, now_ts: int) -> tuple[Refusal | None, bool]:
        """Verify one received message against the link's policy; on success record its stream timestamp.

        Parameters
        ----------
        link : str
            The link it arrived on.
        msg : pymavlink.dialects.v20.common.MAVLink_message
            The decoded message (its frame from ``get_msgbuf()``).
        now_ts : int
            Our clock as a signing timestamp.

        Returns
        -------
        refusal : Refusal or None
            Why it is refused, or None if accepted.  Nothing is counted here (see :meth:`admit`).
        verified : bool
            True if it carried a signature that was checked and is good.
        """
        policy = self.policies.get(link, SigningPolicy.OFF)
        if self._key is None or policy is SigningPolicy.OFF:
            return None, False
        frame = msg.get_msgbuf()
        if not is_signed_frame(frame):
            if policy is SigningPolicy.REQUIRED and msg.get_msgId() not in UNSIGNED_ALLOWED:
                return Refusal.UNSIGNED, False
            return None, False
        if not signature_valid(self._key, frame):
            return Refusal.BAD_SIGNATURE, False
        link_id, ts = signature_fields(frame)
        stream = (link, msg.get_srcSystem(), msg.get_srcComponent(), link_id)
        last = self._streams.get(stream)
        if last is not None and ts <= last:
            return Refusal.REPLAY, False
        if ts + STALE_TICKS < max(self._ts, now_ts):
            return Refusal.STALE, False
        self._streams.pop(stream, None)
        self._streams[stream] = ts
        if len(self._streams) > MAX_STREAMS:
            del self._streams[next(iter(self._streams))]
        self._ts = max(self._ts, ts)
        self.stats.accepted_signed += 1
        self.dirty = True
        return None, True

    def _refuse(self, link: str, reason: Refusal) -> None:
        self.stats.refused[reason] += 1
        self.stats.refused_per_link[link] = self.stats.refused_per_link.get(link, 0) + 1
        self._pending[reason] = self._pending.get(reason, 0) + 1

    def setup_signing(self, link: str, msg, *, verified: bool, peer_loopback: bool, armed: bool,
                      now_ts: int) -> SetupResult:
        """Act on a SETUP_SIGNING (see the module notes for the rules).

        Parameters
        ----------
        link : str
            The link it arrived on.
        msg : pymavlink.dialects.v20.common.MAVLink_setup_signing_message
            The message.
        verified : bool
            It was correctly signed with the current key (from :meth:`check`).
        peer_loopback : bool
            The sender is on a loopback address.
        armed : bool
            The vehicle is armed.
        now_ts : int
            Our clock as a signing timestamp.

        Returns
        -------
        SetupResult
            What happened; a denial is counted as ``Refusal.SETUP_DENIED``.
        """
        if msg.target_system not in (0, self.sysid):
            result = SetupResult.DENIED_TARGET
        elif self.policies.get(link, SigningPolicy.OFF) is SigningPolicy.OFF:
            result = SetupResult.DENIED_POLICY_OFF
        elif armed:
            result = SetupResult.DENIED_ARMED
        elif not (verified or (self._key is None and peer_loopback)):
            result = SetupResult.DENIED_UNTRUSTED
        else:
            new_key = bytes(msg.secret_key)
            if is_zero_key(new_key):
                self._key, result = None, SetupResult.SIGNING_DISABLED
            else:
                self._key, result = new_key, SetupResult.KEY_SET
                self._ts = max(self._ts, now_ts, int(msg.initial_timestamp) & TIMESTAMP_MASK)
            self.key_changed = self.dirty = True
            self._pending[result] = 1
        if result not in (SetupResult.KEY_SET, SetupResult.SIGNING_DISABLED):
            self._refuse(link, Refusal.SETUP_DENIED)
        return result

    # ------------------------------------------------------------------ send
    def sign(self, link: str, frame: bytes, now_ts: int) -> bytes:
        """The frame as ``link`` sends it: signed with the next timestamp if the link is active.

        Parameters
        ----------
        link : str
            The link name.
        frame : bytes
            An unsigned MAVLink 2 frame.
        now_ts : int
            Our clock as a signing timestamp; the stamp used is ``max(now_ts, last + 1)``.

        Returns
        -------
        bytes
            The frame to send (unchanged for an inactive link).
        """
        if not self.active(link):
            return frame
        self._ts = ts = max(now_ts, self._ts + 1) & TIMESTAMP_MASK
        self.stats.signed_out += 1
        self.dirty = True
        return sign_frame(frame, self._key, LINK_IDS.get(link, 2), ts)

    # ------------------------------------------------------------------ report
    def report(self, wall_s: float) -> list[str]:
        """Texts for the operator: SETUP_SIGNING outcomes, and at most one refusal summary per 10 s of wall time.

        Parameters
        ----------
        wall_s : float
            Wall clock, s (any origin; only differences are used).

        Returns
        -------
        list of str
            STATUSTEXT texts to send now (often empty), e.g.
            ``"Signing: refused 12 frames (unsigned 10, replay 2)"``.
        """
        out = [f"Signing: SETUP_SIGNING {r.value}" for r in SetupResult if self._pending.pop(r, 0)]
        counts = [(r, self._pending.get(r, 0)) for r in Refusal if self._pending.get(r, 0)]
        if counts and wall_s >= self._next_report_wall:
            self._next_report_wall = wall_s + REPORT_INTERVAL_S
            total = sum(n for _, n in counts)
            detail = ", ".join(f"{r.value.replace('_', ' ')} {n}" for r, n in counts)
            out.append(f"Signing: refused {total} frame{'s' if total != 1 else ''} ({detail})")
            for r, _ in counts:
                del self._pending[r]
        return out
