"""Start-up on a cold numba cache: the flight stack's kernels compile in a child process while the vehicle flies (shell).

A fresh install's first start compiles every numba kernel (``cache=True``: later starts load them from disk).
The simulator's kernels must be ready before the first step; the flight stack's need not: the EKF's covariance
kernel (``autopilot.estimation.ekf_kernel``), the control kernels (``autopilot.control.inner_kernel`` /
``inner_step``: attitude, rate, mixer, trajectory, ``thrust_to_attitude``) and VIBRATION's fold
(``autopilot.mavlink.telemetry_vibration``) each have a Python form that gives the same doubles (their tests).
So on a cold cache :class:`EkfKernelWarmUp` puts the cold ones on their Python forms, compiles them in one child
process on the other core (each family's ``warm_up``, which writes numba's disk cache) and, once the child is
done, switches them to the compiled kernels (loaded from the cache; VIBRATION's fold switches itself once its
cache is there).  The flight is the same whenever the switch comes; the first datagram comes seconds earlier and
no compile stalls the loop at arming.  On a warm cache or without numba nothing is started.
"""
from __future__ import annotations

import os
import subprocess
import sys

_WARM_UPS = {
    "ekf": "from autopilot.estimation.ekf_kernel import warm_up as w; w()",
    "control": "from autopilot.control.inner_step import warm_up as w; w()",
    "vibration": "from autopilot.mavlink.telemetry_vibration import warm_up as w; w()",
}
_CHILD = "; ".join(_WARM_UPS.values())       # every family (the child runs only the cold ones)
_NICE = "import os; os.nice(10)"             # the child's first statement (lower priority than the vehicle)


def cold_families(estimator) -> list:
    """The kernel families whose compiled form is wanted but not in numba's disk cache.

    Parameters
    ----------
    estimator : object
        The vehicle's estimator (the EKF family counts only for an EKF running its kernel compiled).

    Returns
    -------
    list of str
        Keys of ``_WARM_UPS``, in its order.
    """
    from autopilot.control import inner_kernel, inner_step
    from autopilot.estimation import ekf_kernel
    from autopilot.mavlink import telemetry_vibration as tv
    cold = []
    if getattr(estimator, "kernel_compiled", False) and not ekf_kernel.cache_warm():
        cold.append("ekf")
    if inner_kernel.compiled_default() and not inner_step.cache_warm():
        cold.append("control")
    if tv.numba_default() and not tv.cache_warm():
        cold.append("vibration")
    return cold


#: the child of :class:`SimKernelPrecompile`: the simulator's kernels but the period kernel, for the pickled
#: SimConfig on stdin (the vehicle's own process compiles the period kernel meanwhile)
_SIM_CHILD = ("import pickle, sys; from sitl import dynamics; dynamics.Dynamics.warm_up_period = False; "
              "from sitl.lockstep import Simulation; Simulation(pickle.loads(sys.stdin.buffer.read()))")


def sim_cache_warm() -> bool:
    """True when numba's on-disk index of each of the simulator's three start-up kernels exists (the period
    kernel, the specific force and the fused IMU + ESC sample); False on a cold cache or without numba.

    Returns
    -------
    bool
    """
    from . import plant_jit, sensor_kernel
    if not plant_jit.numba_default():
        return True                                  # nothing to compile
    from autopilot.numba_cache import cache_index_exists
    kernels = (plant_jit.compiled_steps(), plant_jit.compiled_functions()[1],
               sensor_kernel.compiled(sensor_kernel.imu_esc_tuples))
    return all(cache_index_exists(k) for k in kernels)


def _spawn(code: str, stdin=None):
    """``python -c code`` with this checkout first on ``PYTHONPATH``, its output discarded: a compile child."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))
    return subprocess.Popen([sys.executable, "-c", code], env=env, stdin=stdin, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _kill(child) -> None:
    """Stop a compile child if it still runs, and reap it."""
    if child.poll() is None:
        child.kill()
    child.wait()


class SimKernelPrecompile:
    """A cold start's simulator kernels on both cores: a child compiles the specific force and the IMU kernels
    into numba's disk cache while this process compiles the period kernel, then loads theirs.

    Start it just before building the :class:`sitl.lockstep.Simulation` of ``sim_cfg``.  On a warm cache or
    without numba nothing is started.  The compiled code is the same whichever process compiled it; if the
    child is not done when this process needs a kernel, this process compiles it too (the same machine code).

    Parameters
    ----------
    sim_cfg : SimConfig
        The simulation's settings (the kernels' types follow the airframe's rotor count).
    """

    def __init__(self, sim_cfg):
        self._child = None
        try:
            if sim_cache_warm():
                return
            import pickle
            data = pickle.dumps(sim_cfg)
        except Exception:
            return
        try:
            self._child = _spawn(_SIM_CHILD, stdin=subprocess.PIPE)
            self._child.stdin.write(data)
            self._child.stdin.close()
        except OSError:
            self.stop()

    @property
    def pending(self) -> bool:
        """True while the child compiles."""
        return self._child is not None and self._child.poll() is None

    def stop(self) -> None:
        """Stop a child still compiling (at shutdown) and reap it."""
        c, self._child = self._child, None
        if c is not None:
            _kill(c)


class EkfKernelWarmUp:
    """The cold kernels' compile in a child process, and the switch to them (see the module docstring).

    The name stays from when the EKF's was the only such kernel.

    Parameters
    ----------
    estimator : object
        The vehicle's estimator; the EKF family counts only for an
        :class:`autopilot.estimation.ekf.EkfEstimator` running its kernel compiled.
    """

    def __init__(self, estimator):
        self._est = None
        self._child = None
        self.switched = False
        self.families: tuple = ()
        cold = cold_families(estimator)
        from autopilot.control import inner_kernel
        # warm cache: the control kernels would load from disk at their first call, i.e. at arming (~0.1 s each,
        # a stall of the loop at takeoff); :meth:`preload` loads them at the shell's second service instead
        self.preload_pending = "control" not in cold and inner_kernel.compiled_default()
        if not cold:
            return
        try:
            # (niced: on a busy machine the vehicle's own start-up and its ground station come first; the stack
            # flies the Python forms until the child is done)
            self._child = _spawn("; ".join([_NICE] + [_WARM_UPS[f] for f in cold]), stdin=subprocess.DEVNULL)
        except OSError:
            return                                   # the first calls compile them in this process
        self.families = tuple(cold)
        if "ekf" in cold:
            self._est = estimator
            estimator.set_compiled_kernel(False)
        if "control" in cold:
            from autopilot.control import inner_kernel
            inner_kernel.set_compiled_default(False)   # the stack's controllers follow at their next step

    def preload(self) -> None:
        """Load the control kernels from numba's warm disk cache now (once; on the ground, before any arming).

        Their first calls would otherwise load them inside the flight loop at arming.  Without numba, or on a
        cold cache (the child compiles them), nothing is loaded here.
        """
        if not self.preload_pending:
            return
        self.preload_pending = False
        try:
            from autopilot.control import inner_step
            inner_step.warm_up()
        except Exception:                            # (numba missing or broken: the first calls decide)
            pass

    @property
    def pending(self) -> bool:
        """True while the child compiles."""
        return self._child is not None

    def poll(self) -> None:
        """Switch the cold families to their compiled kernels once the child has finished (cheap when nothing is pending).

        A child that failed leaves them on their Python forms (the same results, slower).
        """
        child = self._child
        if child is None or child.poll() is None:
            return
        self._child = None
        if child.returncode == 0:
            if self._est is not None:
                self._est.set_compiled_kernel(True)
            if "control" in self.families:
                from autopilot.control import inner_kernel
                inner_kernel.set_compiled_default(True)
            self.switched = True

    def stop(self) -> None:
        """Stop a child still compiling (at shutdown); the families it was compiling stay on their Python forms."""
        if self._child is not None:
            _kill(self._child)
            self._child = None
