"""Rehearsal campaigns: N seeded in-process flights of one mission through the flight stack, on Dask distributed.

    from gcs_scripts.rehearsal import Conditions, mission_from_world, run_campaign, write_outputs
    result = run_campaign(mission_from_world(world, goal), 20, seed=1, conditions=Conditions(wind_m_s=(0, 5)))

Modules: :mod:`.mission` (the mission as MISSION_ITEM_INT rows, from a world + goal or MAVSDK items),
:mod:`.planfile` (QGC ``.plan`` in and out), :mod:`.conditions` (what a run's seed draws), :mod:`.flight` (one
run, in process), :mod:`.record` (the run's record, judged on truth), :mod:`.campaign` (``run_campaign`` on
Dask), :mod:`.report` / :mod:`.plots` (table, CSV, JSON, PNG).  The command line is ``python -m gcs_scripts.rehearse``.
"""
from .campaign import CampaignResult, local_cluster, run_campaign, wilson_interval
from .conditions import Conditions, FaultKind, FaultRequest, RunSpec, draw_run, parse_fault_request, parse_range
from .mission import MissionError, RehearsalMission, mission_from_mavsdk_items, mission_from_world
from .planfile import mission_from_plan_file, write_plan_file
from .record import RECORD_FIELDS, Outcome, RunRecord
from .report import ProgressBar, summary_lines, table, write_outputs

__all__ = ["run_campaign", "CampaignResult", "local_cluster", "wilson_interval", "Conditions", "FaultKind",
           "FaultRequest", "RunSpec", "draw_run", "parse_fault_request", "parse_range", "MissionError",
           "RehearsalMission", "mission_from_mavsdk_items", "mission_from_plan_file", "mission_from_world",
           "write_plan_file", "RECORD_FIELDS", "Outcome", "RunRecord", "ProgressBar", "summary_lines", "table", "write_outputs"]
