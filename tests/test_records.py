"""The journal's record schema: each kind made and read in one place, and a journal written by
an earlier version (tests/data/run-v4) read by it."""

from pathlib import Path

from evofarm.server import journal, records


def test_each_kind_reads_back_what_it_wrote():
    for rec in (records.RunStart(2, 12.5, 4, "farm-a", 7), records.RunStart(0, 0.0, None, None),
                records.Result(17, 3.25, {"alpha": 0.5}, "w-1", 1.5), records.Failed(18, "simulation raised", 2.0)):
        assert records.read(rec.record()) == rec
    assert records.read({"k": "tournament", "n": 1, "offspring": []}) is None  # a strategy's own


def test_a_journal_of_an_earlier_version_reads_whole():
    found = journal.read(Path(__file__).parent / "data" / "run-v4" / "journal.bin")
    typed = [records.read(r) for r in found.records]
    results = [r for r in typed if isinstance(r, records.Result)]
    assert not found.problem and len(results) == 60 and all(r.worker for r in results)
    (start,) = records.runs(found.records)
    assert start.epoch == 0 and start.seed == 11 and start.farm == "run"
    assert {records.kind(r) for r, t in zip(found.records, typed) if t is None} == {"tournament"}
