"""Ctrl-C for rehearsal campaigns: a flag in the main process, SIGINT ignored by the LocalCluster's workers.

Why a flag: a KeyboardInterrupt raised wherever the main thread happens to be can land inside a finaliser (a Dask
``Future.__del__`` runs whenever a future is dropped), where Python prints "Exception ignored in ..." and drops
it: the campaign then went on to its end.  With :class:`InterruptFlag` SIGINT only sets an event, and the gather
loop (``campaign._collect``) looks at it at least every ``POLL_S``.
"""
from __future__ import annotations

import signal
import threading

__all__ = ["InterruptFlag", "IgnoreSigintPlugin"]


class InterruptFlag:
    """Ctrl-C as a flag: a context manager that makes SIGINT set :attr:`event` instead of raising.

    Installed only in the main thread (elsewhere Python forbids signal handlers: then it does nothing and
    KeyboardInterrupt is raised as usual).  A second SIGINT while the flag is set raises KeyboardInterrupt (the
    user insists).  The previous handler is restored on exit.

    Attributes
    ----------
    event : threading.Event
        Set by the first SIGINT.
    """

    def __init__(self):
        self.event = threading.Event()
        self._previous = None

    def __enter__(self) -> "InterruptFlag":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

    def _on_sigint(self, signum, frame) -> None:
        # a second Ctrl-C raises (e.g. to leave a cluster shutdown that hangs); in the gather loop it is caught
        # and means the same as the first
        if self.event.is_set():
            raise KeyboardInterrupt
        self.event.set()

    @property
    def is_set(self) -> bool:
        """True once Ctrl-C arrived."""
        return self.event.is_set()


def _ignore_sigint() -> None:
    """Ignore SIGINT in this process if this is its main thread (a worker's event loop runs there)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


try:
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPlugin
except ImportError:                             # pragma: no cover - distributed is a dependency
    _WorkerPlugin = object


class IgnoreSigintPlugin(_WorkerPlugin):
    """Dask worker plugin: the worker process ignores SIGINT (also a worker its nanny restarts later).

    A terminal's Ctrl-C goes to the whole foreground process group, the LocalCluster's worker processes included;
    the campaign's main process decides what Ctrl-C means (:class:`InterruptFlag`).
    """

    idempotent = True
    name = "rehearsal-ignore-sigint"

    def setup(self, worker) -> None:
        """Install SIG_IGN for SIGINT (the plugin's setup runs on the worker's event loop, its main thread).

        Parameters
        ----------
        worker : distributed.Worker
            The worker (unused).
        """
        _ignore_sigint()
