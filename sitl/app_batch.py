"""The batch of control ticks of ``python -m sitl --speed 0`` without a localizer, bus or ULog (shell).

:meth:`sitl.app.VehicleApp.run`'s general batch checks, every tick, the pacing target, the external localizer,
the ULog, the bus and the bus's batch length; at ``--speed 0`` with none of them each check is constantly
false, so :func:`lean_batch` runs the same steps in the same order without them: tick, ``on_status``, the
calibration poser, and the wall-clock slice every fourth tick.
"""
from __future__ import annotations


def lean_batch(app, sim, poser, tick, on_status, monotonic, slice_end: float) -> int:
    """Run control ticks until ``app.running`` turns false or the wall-clock slice is over.

    The calibration poser is asked only when the status carries a calibration or the poser still holds a
    pose (a target or the simulation's held attitude); otherwise its ``update`` would change nothing (no
    target means no turn in progress and no side applied, and the simulation holds no pose).

    Parameters
    ----------
    app : sitl.app.VehicleApp
        The vehicle (``app.running`` is read every tick: a signal handler clears it).
    sim : sitl.lockstep.Simulation
        The simulation (``cal_pose``: the attitude a calibration holds, or None).
    poser : sitl.calibration_poser.CalibrationPoser
        The simulated user of a calibration.
    tick, on_status, monotonic : callable
        ``app.vehicle_core.tick`` (returns the FlightStatus), ``app.vehicle.on_status``, ``time.monotonic``.
    slice_end : float
        Monotonic wall time after which the batch ends (checked every fourth tick), s.

    Returns
    -------
    int
        The ticks run.
    """
    ran = 0
    held = poser.target is not None or sim.cal_pose is not None
    while app.running:
        status = tick()
        on_status(status)
        if held or status.calibration is not None:
            poser.update(sim, status)
            held = poser.target is not None or sim.cal_pose is not None
        ran += 1
        if not ran & 3 and monotonic() > slice_end:
            break
    return ran
