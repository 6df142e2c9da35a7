"""Wiring (shell side of ``sitl``): a Simulation with the flight stack flying it.

The simulator core (dynamics, sensors, environment, world, lockstep) imports only the autopilot's
hardware interface (``autopilot.messages``) and the one conversion module (``autopilot.frames``); this
module is where the two halves meet, like PX4's SITL start script.
"""
from __future__ import annotations

from autopilot.flight_stack import FlightStack
from autopilot.params import ParamStore, build_registry

from .lockstep import SimConfig, Simulation


def estimator_factory(kind: str):
    """'ekf' -> the filterpy EKF localizer; 'truth' -> none (fly on ground truth)."""
    if kind == "truth":
        return None
    from autopilot.estimation.ekf import Estimator
    return Estimator


def make_vehicle(cfg: SimConfig, params: ParamStore | None = None, *, truth_control: bool = False,
                 world=None) -> Simulation:
    params = params if params is not None else build_registry()
    est_cls = None if truth_control else estimator_factory("ekf")

    def factory(sim: Simulation) -> FlightStack:
        est = est_cls(params) if est_cls is not None else None
        st = FlightStack(sim.af.geometry(), params, est, truth_control=truth_control)
        st.origin_truth = sim.cfg.home_lla
        return st
    return Simulation(cfg, factory, world=world)
