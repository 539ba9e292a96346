"""How many results a worker puts in one report (worker/client.py: batch_size)."""

from evofarm.worker.client import BATCH_S, MAX_RESULTS, batch_size


def test_long_evaluations_go_one_per_report_short_ones_share_a_message():
    assert batch_size(None) == 1  # nothing known yet
    assert batch_size(0.38) == 1  # a full-length darwin-e16 evaluation
    assert batch_size(BATCH_S) == 1
    assert batch_size(0.01) == 10  # ~100 ms of evaluation per report
    assert batch_size(0.012) == 8
    assert batch_size(0.0) == MAX_RESULTS and batch_size(1e-5) == MAX_RESULTS
    assert batch_size(0.01, batch_s=0.0) == 1  # batching off
