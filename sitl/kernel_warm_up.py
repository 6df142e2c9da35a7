"""Start-up on a cold numba cache: the EKF's kernel compiles in a child process while the vehicle flies (shell).

A fresh install's first start compiles every numba kernel (``cache=True``: later starts load them from disk).
The simulator's kernels must be ready before the first step; the EKF's covariance kernel need not: its Python
form gives the same doubles (``tests/unit/test_ekf_kernel.py``).  So on a cold cache :class:`EkfKernelWarmUp`
puts the EKF on the Python kernel, compiles the kernel in a child process on the other core
(:func:`autopilot.estimation.ekf_kernel.warm_up`, which writes numba's disk cache) and, once the child is done,
switches the EKF to the compiled kernel (loaded from the cache).  The flight is the same whenever the switch
comes; the first datagram comes seconds earlier.  On a warm cache, without numba or without an onboard EKF,
nothing is started.
"""
from __future__ import annotations

import os
import subprocess
import sys

_CHILD = "from autopilot.estimation.ekf_kernel import warm_up; warm_up()"


class EkfKernelWarmUp:
    """The EKF kernel's compile in a child process, and the switch to it (see the module docstring).

    Parameters
    ----------
    estimator : object
        The vehicle's estimator; only an :class:`autopilot.estimation.ekf.EkfEstimator` running its kernel
        compiled is concerned.
    """

    def __init__(self, estimator):
        self._est = None
        self._child = None
        self.switched = False
        from autopilot.estimation import ekf_kernel
        if not getattr(estimator, "kernel_compiled", False) or ekf_kernel.cache_warm():
            return
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))
        try:
            self._child = subprocess.Popen([sys.executable, "-c", _CHILD], env=env, stdin=subprocess.DEVNULL,
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        except OSError:
            return                                   # the first prediction compiles it in this process
        self._est = estimator
        estimator.set_compiled_kernel(False)

    @property
    def pending(self) -> bool:
        """True while the child compiles."""
        return self._child is not None

    def poll(self) -> None:
        """Switch the EKF to the compiled kernel once the child has finished (cheap when nothing is pending).

        A child that failed leaves the EKF on the Python kernel (the same results, slower).
        """
        child = self._child
        if child is None or child.poll() is None:
            return
        self._child = None
        if child.returncode == 0:
            self._est.set_compiled_kernel(True)
            self.switched = True

    def stop(self) -> None:
        """Stop a child still compiling (at shutdown)."""
        if self._child is not None:
            self._child.kill()
            self._child.wait()
            self._child = None
