"""Input side of :class:`autopilot.estimation.external.ExternalEstimator`: the localizer's records.

A mixin: :meth:`FeedMixin.feed` validates one decoded record of the localizer's output topics and keeps
the newest of each kind as pending; the estimator applies them at its next ``update``.
"""
from __future__ import annotations

import math


def _fin(*vals) -> bool:
    """Whether every value is a finite int or float."""
    for v in vals:
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            return False
    return True


def _short(name: str) -> str:
    """The last component of a topic name."""
    return name.rsplit("/", 1)[-1]


class FeedMixin:
    """Record intake of the external estimator (validation, staleness, pending records)."""

    def feed(self, name: str, record, wall: float | None = None) -> bool:
        """One decoded record of a localizer topic.

        Parameters
        ----------
        name : str
            Topic name ending in ``vehicle_odometry``, ``vehicle_local_position`` or
            ``estimator_status`` (others are ignored).
        record : tuple or dict
            A ``decode_values()`` row (schema order) or a ``decode()`` dict (:mod:`autopilot.bus_encoding`).
        wall : float, optional
            Wall-clock receive time, s (link diagnostics only: :attr:`last_rx_wall`).

        Returns
        -------
        bool
            Whether it was accepted (applied at the next :meth:`update`); malformed records count in
            ``rejected``, old ones in ``stale``.
        """
        kind = _short(name)
        try:
            rec = self._as_tuple(kind, record)
        except (KeyError, TypeError, ValueError, IndexError):
            self.rejected += 1
            return False
        if rec is None:
            return False
        self.received += 1
        if wall is not None:
            self.last_rx_wall = wall
        ts = rec[1]
        if not isinstance(ts, int):
            self.rejected += 1
            return False
        if kind == "vehicle_odometry":
            return self._accept_odometry(rec, ts)
        if kind == "vehicle_local_position":
            newest = self._p_lpos[1] if self._p_lpos is not None else (self._lpos[1] if self._lpos else None)
            if newest is not None and ts <= newest:
                self.stale += 1
                return False
            self._p_lpos = rec
            return True
        if kind == "estimator_status":
            if self._stat_t is not None and ts <= self._stat_t:
                self.stale += 1
                return False
            self._stat = rec
            self._stat_t = ts
            return True
        return False

    def _accept_odometry(self, rec: tuple, ts: int) -> bool:
        """Keep a finite, normalisable, newer vehicle_odometry record as the pending one."""
        p, q, v = rec[3:6], rec[6:10], rec[11:14]
        if not (_fin(*p, *q, *v) and all(abs(c) < 1e7 for c in p + v)):
            self.rejected += 1
            return False
        nq = math.sqrt(sum(c * c for c in q))
        if not (0.5 < nq < 1.5):
            self.rejected += 1
            return False
        newest = self._p_odom[1] if self._p_odom is not None else self._base_t
        if newest is not None and ts <= newest:
            self.stale += 1
            return False
        self._p_odom = rec
        self.received_sample_us = ts
        return True

    @staticmethod
    def _as_tuple(kind: str, record):
        """The record as a tuple in schema order; None for topics not used; raises on malformed ones."""
        if kind not in ("vehicle_odometry", "vehicle_local_position", "estimator_status"):
            return None
        if isinstance(record, dict):
            from autopilot import bus_encoding as enc
            return tuple(record[n] for n in enc.schema("fmu/out/" + kind).names)
        rec = tuple(record)
        need = {"vehicle_odometry": 29, "vehicle_local_position": 23, "estimator_status": 17}[kind]
        if len(rec) < need:
            raise ValueError("short record")
        return rec
