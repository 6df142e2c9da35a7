"""The one lockstep composition: a :class:`~sitl.lockstep.Simulation` flown by the flight stack.

The simulator core (dynamics, sensors, environment, world, lockstep) knows nothing of the flight
stack; the flight stack knows nothing of the simulator.  This module is where the two halves meet,
like PX4's SITL start script: every control tick it samples the sensors, steps the stack with a
typed :class:`~autopilot.stack_io.StackInput`, applies the motor outputs of the returned
:class:`~autopilot.stack_io.FlightStatus` and integrates the physics.

``python -m sitl`` (one vehicle or a fleet), the closed-loop tests and the benchmarks all fly through
:class:`Vehicle`; split mode runs the same :class:`Simulation` stepping against a remote flight stack
(:mod:`sitl.hil_server`) and the same :class:`FlightStack` against a remote simulator
(:mod:`autopilot.shell.hil_client`).
"""
from __future__ import annotations

from autopilot.estimation.factory import make_estimator
from autopilot.flight_stack import FlightStack
from autopilot.param_table import build_registry
from autopilot.params import ParamStore
from autopilot.stack_io import FlightStatus, StackInput

from .faults import FaultSchedule
from .lockstep import SimConfig, Simulation
from .records import builder

_stack_input = builder(StackInput)


class Vehicle:
    """Simulation and flight stack in lockstep (one process, deterministic).

    Parameters
    ----------
    sim : Simulation
        The simulated world.
    stack : FlightStack
        The flight stack flying it.
    truth_control : bool
        Hand the stack the true state every tick (it flies on it).
    faults : FaultSchedule or None
        Motor faults applied to the plant (not the stack) at the first tick at or after their time.
    """

    def __init__(self, sim: Simulation, stack: FlightStack, *, truth_control: bool = False,
                 faults: FaultSchedule | None = None):
        self.sim = sim
        self.faults = faults if faults is not None else FaultSchedule()
        self.stack = stack
        self.truth_control = truth_control
        self.status: FlightStatus = stack.status
        self.frame = None                 # the sensor frame of the last tick
        self.on_sensors = None            # optional hook: on_sensors(frame) before the stack steps on it

    @property
    def t_us(self) -> int:
        """Vehicle time, us."""
        return self.sim.t_us

    def schedule_faults(self, faults) -> None:
        """Add motor faults to the schedule (applied to the plant at their vehicle time).

        Parameters
        ----------
        faults : iterable of ScheduledFault
            Faults with their start times (vehicle time, us), e.g. from :func:`sitl.faults.parse_fault_spec`.
        """
        for f in faults:
            self.faults.add(f)

    def tick(self) -> FlightStatus:
        """One control period: sensors -> flight stack -> actuators -> physics.

        Returns
        -------
        FlightStatus
            The flight stack's status of this tick (its ``events`` are this tick's only).
        """
        sim = self.sim
        if self.faults._pending:                  # FaultSchedule.due's own first test, inlined
            for fault in self.faults.due(sim.t_us):
                sim.set_motor_fault(fault)
        frame = sim.sample_sensors()
        truth = sim.truth_state() if self.truth_control else None
        self.frame = frame
        if self.on_sensors is not None:
            self.on_sensors(frame)
        status = self.stack.step(sim.t_us, _stack_input(frame, sim.voltage_v, sim.current_a, sim.crashed, truth))
        sim.actuate(status.motors, status.armed)
        sim.advance()
        self.status = status
        return status

    def run_until(self, t_us: int, on_status=None) -> None:
        """Tick until vehicle time reaches ``t_us`` (us); ``on_status(status)`` is called after every tick.

        Parameters
        ----------
        t_us : int
            Vehicle time to reach, us (ticks while the time is below it; none if already there).
        on_status : callable or None
            Called with each tick's :class:`~autopilot.stack_io.FlightStatus`.
        """
        while self.sim.t_us < t_us:
            st = self.tick()
            if on_status is not None:
                on_status(st)

    def run_for(self, seconds: float, on_status=None) -> None:
        """Tick for ``seconds`` of vehicle time (s).

        Parameters
        ----------
        seconds : float
            Vehicle time to fly, s (rounded to whole us; whole control periods are ticked until the
            time is reached).
        on_status : callable or None
            Called with each tick's :class:`~autopilot.stack_io.FlightStatus`.
        """
        self.run_until(self.sim.t_us + int(round(seconds * 1e6)), on_status)

    def command(self, cmd):
        """Send a typed command (:mod:`autopilot.stack_io`) to the stack at the current vehicle time.

        Parameters
        ----------
        cmd : Arm, Disarm, SetMode, Takeoff, ... or SetMissionCurrent
            The typed command.

        Returns
        -------
        CommandResult
            MAV_RESULT and a text for the pilot ('' = none).
        """
        r = self.stack.command(cmd, self.sim.t_us)
        self.status = self.stack.status          # fresh after the command (events stay with the steps)
        return r


def make_stack(sim: Simulation, params: ParamStore, *, estimator="ekf",
               truth_control: bool = False) -> FlightStack:
    """The flight stack for ``sim``'s airframe, with the estimator named ``estimator`` (see ``make_estimator``).

    Parameters
    ----------
    sim : Simulation
        Gives the airframe geometry and, for truth control, the local-frame origin (home).
    params : ParamStore
        The parameter registry.
    estimator : str or Estimator or None
        An estimator object, or its kind for ``make_estimator``: "ekf" (in-process EKF), "external" (the
        localizer process's estimate, via the bus) or "truth".
    truth_control : bool
        Fly on the true state (the estimator, if any, still runs and is reported).
    """
    est = make_estimator(estimator, params, truth_control=truth_control) if isinstance(estimator, str) else estimator
    return FlightStack(sim.af.geometry(), params, est, truth_control=truth_control,
                       truth_origin_lla=sim.cfg.home_lla)


def make_vehicle(cfg: SimConfig, params: ParamStore | None = None, *, truth_control: bool = False,
                 world=None, estimator: str = "ekf") -> Vehicle:
    """A simulated vehicle flown by the in-process flight stack.

    Parameters
    ----------
    cfg : SimConfig
        Simulation configuration.
    params : ParamStore or None
        Parameter registry (default: a fresh one with PX4 defaults).
    truth_control : bool
        Fly on ground truth instead of the estimate.
    world : World or None
        Obstacles.
    estimator : str
        Estimator kind for :func:`autopilot.estimation.make_estimator`.
    """
    params = params if params is not None else build_registry()
    sim = Simulation(cfg, world=world)
    stack = make_stack(sim, params, estimator=estimator, truth_control=truth_control)
    return Vehicle(sim, stack, truth_control=truth_control)
