"""STATUSTEXT rate limit (sans-I/O, PX4-style): each distinct text at most once per second of wall time.

PX4's ``mavlink_log`` drops a repeat of the same text within a short window so a stream of refused
frames cannot flood a ground station.  Here a text (the whole text: a long one sent as MAVLink 2
chunks counts once) is allowed when it was not sent within ``min_interval_s`` of wall time; repeats
are dropped and counted.  Different texts are unaffected.  The clock is an argument (a fake wall
clock in tests).

Bound: at most ``max_texts`` remembered texts (default 64); texts older than ``min_interval_s`` are
forgotten first, then the least recently sent ones (which only lets a flood of more than 64 distinct
texts a second through, each once).
"""
from __future__ import annotations

MIN_INTERVAL_S = 1.0
MAX_TEXTS = 64


class TextRateLimiter:
    """Allow each distinct STATUSTEXT at most once per ``min_interval_s`` of wall time.

    Parameters
    ----------
    min_interval_s : float
        Shortest wall time between two sends of the same text, s.
    max_texts : int
        Most texts remembered at once.

    Attributes
    ----------
    dropped : int
        Repeats dropped since start.
    """

    def __init__(self, min_interval_s: float = MIN_INTERVAL_S, max_texts: int = MAX_TEXTS):
        self.min_interval_s = min_interval_s
        self.max_texts = max_texts
        self._last_sent_wall: dict[bytes, float] = {}     # least recently sent first
        self.dropped = 0

    def allow(self, text: bytes, wall_s: float) -> bool:
        """True if ``text`` may go out now; a repeat within ``min_interval_s`` is dropped (and counted).

        Parameters
        ----------
        text : bytes
            The whole text (before chunking).
        wall_s : float
            Wall time, s (any monotonic origin).

        Returns
        -------
        bool
            Whether to send it.
        """
        last = self._last_sent_wall.get(text)
        if last is not None and 0.0 <= wall_s - last < self.min_interval_s:
            self.dropped += 1
            return False
        self._last_sent_wall.pop(text, None)
        if len(self._last_sent_wall) >= self.max_texts:
            self._forget(wall_s)
        self._last_sent_wall[text] = wall_s
        return True

    def _forget(self, wall_s: float) -> None:
        old = [t for t, w in self._last_sent_wall.items() if not 0.0 <= wall_s - w < self.min_interval_s]
        for t in old:
            del self._last_sent_wall[t]
        while len(self._last_sent_wall) >= self.max_texts:
            del self._last_sent_wall[next(iter(self._last_sent_wall))]

    def __len__(self) -> int:
        return len(self._last_sent_wall)
