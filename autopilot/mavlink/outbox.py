"""What the sans-I/O protocol handlers hand back to the shell.

Every handler (mission, parameter, command, ...) returns ``list[Out]``: a decoded-style pymavlink
message object plus the peer it is for.  The shell encodes it with its :class:`~autopilot.mavlink.codec.Codec`
(our sysid/compid, MAVLink 2) and writes it to that peer; ``peer=None`` means "broadcast on every link".
``peer`` is opaque here: whatever hashable the caller passed in with the request (typically
``(link_name, (ip, port))``), so replies go back to the requester.

:class:`StatusEvent` is an operator-facing notice a handler wants shown (the shell turns it into a
STATUSTEXT, PX4 style); handlers collect them and expose ``take_events()``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Hashable, NamedTuple


class Out(NamedTuple):
    """One message to send.  ``peer=None``: broadcast to all links/peers.

    A named tuple (built and unpacked at the telemetry rate: a frozen dataclass cost ~4x as much to build);
    ``Out(msg, peer)``, ``out.msg``, ``out.peer`` and ``msg, peer = out`` all work.

    Attributes
    ----------
    msg : pymavlink.dialects.v20.common.MAVLink_message
        The message object (the shell encodes it with our identity).
    peer : hashable or None
        The opaque return address the request came with, or None to broadcast.
    """
    msg: Any
    peer: Hashable | None = None


@dataclass(frozen=True, slots=True)
class StatusEvent:
    """Something worth a STATUSTEXT (MAV_SEVERITY ``severity``; ``text`` ≤ 50 chars is best).

    Attributes
    ----------
    severity : int
        ``MAV_SEVERITY`` (``SEV_*``: 0 emergency .. 7 debug).
    text : str
        The notice for the operator.
    """
    severity: int
    text: str
