"""Fuzzing both links of ``python -m sitl`` at 10**4 datagrams (issue 12 item 4; the bench runs 10**6).

The code is the bench's (``bench/fuzz_mavlink.py``): instances 62 (signing off) and 63 (signing required on both
links; reserved with ``tests.e2e.vehicle_procs.claim_instance``), loopback targets bound by the bench,
``--no-zenoh``. Each run: 0 handler exceptions, the process stays up and stops cleanly, heartbeats on both target
ports never pause more than 1.5 s; with signing required, the signed ground station reads the same parameters,
mission, fence, rally, arming and mode before and after.
"""
from __future__ import annotations

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "bench"))

from fuzz_mavlink import report, run_fuzz          # noqa: E402
from sitl_probe import udp_free, vehicle_ports     # noqa: E402

from tests.e2e.vehicle_procs import claim_instance  # noqa: E402

pytestmark = pytest.mark.e2e
FRAMES = 10 ** 4


@pytest.mark.parametrize("signing,instance", [("off", 62), ("required", 63)])
def test_fuzz_both_links(signing, instance, tmp_path):
    if not claim_instance(instance) or not all(udp_free(p) for p in vehicle_ports(instance)):
        pytest.skip(f"instance {instance}: held by another test process or its UDP ports are taken")
    res = run_fuzz(FRAMES, 20000.0, signing, instance, seed=instance, log_dir=str(tmp_path),
                   progress=lambda text: None)
    text = report(res)
    print(text)
    assert res.sent == FRAMES, text
    assert res.alive and res.exit_code == 0, text + "\n" + res.log_tail
    assert res.counters is not None and res.counters["handler_errors"] == 0, text
    assert all(g <= 1.5 for g in res.gaps_s.values()) and len(res.gaps_s) == 2, text
    if signing == "required":
        assert res.after is not None and res.changes == [], text
        assert res.counters["signing_refused"] > 0, text
