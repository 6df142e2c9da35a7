"""Test-only run functions for rehearsal campaigns (importable by Dask workers: ``tests.e2e.rehearsal_hooks``)."""
from __future__ import annotations

import os

from gcs_scripts.rehearsal.flight import fly_run

EXIT_SEED = 21          # the run whose worker process dies


def exit_on_seed(mission, spec):
    """Fly the run, except that the run of seed :data:`EXIT_SEED` kills its worker process (``os._exit``).

    Parameters
    ----------
    mission : RehearsalMission
        The mission.
    spec : RunSpec
        The run.

    Returns
    -------
    RunRecord
    """
    if spec.seed == EXIT_SEED:
        os._exit(17)
    return fly_run(mission, spec)
