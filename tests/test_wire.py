"""The wire format: msgpack maps of plain types, validated before they touch state."""

import msgpack
import pytest

from evofarm.common import wire
from evofarm.common.errors import ValidationError


RESULT = {"task_id": 3, "lease": "ab", "outcome": "result", "fitness": 1.5}


def test_round_trip_of_every_message_type():
    msg = wire.decode(wire.encode("get_task", worker="w", host="h", wait_s=2.5, count=4), "get_task")
    assert msg == {"v": wire.PROTOCOL, "type": "get_task", "worker": "w", "host": "h", "wait_s": 2.5, "count": 4}
    report = wire.encode("report", worker="w", host="h", next=2, results=[
        dict(RESULT, components={"alpha": 0.1, "reason": "time limit"}), dict(RESULT, task_id=4, outcome="failed", reason="x")])
    got = wire.decode(report, ("report",))
    assert got["results"][0]["components"]["reason"] == "time limit" and got["results"][1]["reason"] == "x"
    tasks = wire.encode("tasks", farm="f", experiment="e", tasks=[
        {"task_id": 1, "lease": "l", "individual": 7, "genome": {"layout": "x", "values": [0.5, 1.0]}}])
    assert wire.decode(tasks, "tasks")["tasks"][0]["genome"]["values"] == [0.5, 1.0]
    genome = {"layout": "x", "values": b"\x00" * 16}  # genomes travel as float64 bytes
    tasks = wire.encode("tasks", farm="f", experiment="e", tasks=[{"task_id": 1, "lease": "l", "individual": 7, "genome": genome}])
    assert wire.decode(tasks, "tasks")["tasks"][0]["genome"] == genome


def test_encode_refuses_what_decode_would_refuse():
    with pytest.raises(ValidationError):
        wire.encode("get_task", worker="w")  # missing host
    with pytest.raises(ValidationError):
        wire.encode("report", worker="w", host="h", results=[dict(RESULT, fitness=float("nan"))])


V = wire.PROTOCOL


@pytest.mark.parametrize("payload, words", [
    (None, "empty"),
    (b"", "not a msgpack"),
    (b"\xc1", "not a msgpack"),
    (b"\x93\x01\x02", "not a msgpack"),  # truncated array
    (msgpack.packb([1, 2]), "must be a map"),
    (msgpack.packb({"type": "none"}), "protocol version"),
    (msgpack.packb({"v": 1, "type": "none"}), "protocol version"),
    (msgpack.packb({"v": V, "type": "boom"}), "unknown message type"),
    (msgpack.packb({"v": V, "type": "get_task", "worker": "w"}), "missing field 'host'"),
    (msgpack.packb({"v": V, "type": "get_task", "worker": 1, "host": "h"}), "expected a name of 1 to 300 characters"),
    (msgpack.packb({"v": V, "type": "get_task", "worker": "w" * 301, "host": "h"}), "str of 301 characters"),
    (msgpack.packb({"v": V, "type": "get_task", "worker": "", "host": "h"}), "expected a name"),
    (msgpack.packb({"v": V, "type": "get_task", "worker": "w", "host": "h", "x": 1}), "unknown field"),
    (msgpack.packb({"v": V, "type": "ack", "acks": [{"task_id": True, "status": "s"}]}), r"ack.acks\[0\].task_id: expected int"),
    (msgpack.packb({"v": V, "type": "report", "worker": "w", "host": "h", "results": [dict(RESULT, fitness=float("inf"))]}),
     r"report.results\[0\].fitness: expected num"),
    (msgpack.packb({"v": V, "type": "report", "worker": "w", "host": "h", "results": [RESULT, 5]}),
     r"report.results\[1\]: expected map"),
    (msgpack.packb({"v": V, "type": "report", "worker": "w", "host": "h", "results": [dict(RESULT, x=1)]}),
     r"results\[0\]: unknown field 'x'"),
    (msgpack.packb({"v": V, "type": "report", "worker": "w", "host": "h", "results": [{"task_id": 1}]}),
     r"results\[0\]: missing field 'lease'"),
    (msgpack.packb({"v": V, "type": "report", "worker": "w", "host": "h", "results": [RESULT] * (wire.MAX_BATCH + 1)}),
     "at most 64 maps"),
    (msgpack.packb({"v": V, "type": "tasks", "farm": "f", "experiment": "e", "tasks": {"task_id": 1}}),
     "expected a list"),
    (msgpack.packb({"v": V, "type": "status", "status": {"deep": [float("nan")]}}), "non-finite"),
    (msgpack.packb({"v": V, "type": "status", "status": {1: 2}}), "not a msgpack"),
    (msgpack.packb(msgpack.ExtType(1, b"x")), "extension"),
    (msgpack.packb({"v": V, "type": "get_task", "worker": "w" * (wire.MAX_TEXT + 1), "host": "h"}), "not a msgpack"),
    (b"\x00" * (wire.MAX_MESSAGE + 1), "cap"),
])
def test_bad_payloads_are_refused_with_a_reason(payload, words):
    with pytest.raises(ValidationError, match=words):
        wire.decode(payload)


def test_deep_nesting_is_refused():
    value = 1
    for _ in range(20):
        value = [value]
    with pytest.raises(ValidationError, match="deeply"):
        wire.decode(msgpack.packb({"v": V, "type": "status", "status": {"x": value}}))


def test_a_message_of_another_type_is_refused_where_it_does_not_belong():
    with pytest.raises(ValidationError, match="not one of"):
        wire.decode(wire.encode("none"), "get_task")


def test_a_shallow_encode_still_checks_the_fields():
    """The server's hot replies skip the walk over nested values, never the schema."""
    with pytest.raises(ValidationError):
        wire.encode("ack", deep=False, acks=[{"task_id": "1", "status": "applied"}])
    with pytest.raises(ValidationError):
        wire.encode("ack", deep=False, acks=[{"task_id": 1}])
    acks = [{"task_id": 1, "status": "applied"}]
    assert wire.decode(wire.encode("ack", deep=False, acks=acks), "ack")["acks"] == acks


def _variants(rng, value, depth=0):
    """A value, or one of its corruptions: another type, a non-finite number, a nesting."""
    pick = rng.random()
    if pick < 0.7 or depth > 3:
        return value
    return [True, 1, 2.5, float("nan"), float("inf"), "s", b"b", None, [], {}, [float("nan")],
            {"k": float("-inf")}, {"k": [1, {"j": None}]}, {1: 2}][int(rng.integers(14))]


def _messages(rng, count):
    valid = [
        {"v": V, "type": "get_task", "worker": "w", "host": "h", "wait_s": 2.5, "count": 4, "evaluation": 1},
        {"v": V, "type": "report", "worker": "w", "host": "h", "next": 2, "results": [
            dict(RESULT, components={"a": 0.1, "b": [1.0, 2.0], "c": {"d": "e"}}, eval_s=0.5),
            dict(RESULT, outcome="failed", reason="x")]},
        {"v": V, "type": "tasks", "farm": "f", "experiment": "e", "hold": 3, "tasks": [
            {"task_id": 1, "lease": "l", "individual": 7, "genome": {"layout": "x", "values": b"\0" * 16}}]},
        {"v": V, "type": "ack", "acks": [{"task_id": 1, "status": "applied"}]},
        {"v": V, "type": "status", "status": {"grid": [[1.0, None]], "x": {"y": [True, "z"]}}},
        {"v": V, "type": "pong", "worker": "w", "host": "h", "task_id": 3, "frame": 9},
    ]
    for _ in range(count):
        msg = {k: v if k in ("v", "type") else _variants(rng, v)
               for k, v in valid[int(rng.integers(len(valid)))].items() if k in ("v", "type") or rng.random() > 0.05}
        for key in ("results", "tasks", "acks"):
            if isinstance(msg.get(key), list):
                msg[key] = [{k: _variants(rng, v, 1) for k, v in item.items() if rng.random() > 0.05}
                            if isinstance(item, dict) else item for item in msg[key]]
        if rng.random() < 0.05:
            msg["extra"] = 1
        yield msg


def test_the_quick_check_accepts_nothing_the_one_by_one_check_refuses():
    """`_check` takes the quick path (`_fits`) when it can: for corrupted messages of every type,
    what it accepts the field-by-field check accepts too, and what the quick path refuses goes
    there to be refused with a reason or accepted."""
    import numpy as np

    rng, quick = np.random.default_rng(3), 0
    for msg in _messages(rng, 4000):
        for deep in (True, False):
            try:
                wire._check(msg, deep)
            except ValidationError:
                accepted = False
            else:
                accepted = True
            try:
                wire._check_fields(msg["type"], msg, wire.SCHEMAS[msg["type"]], ("v", "type"), 1 if deep else None)
            except ValidationError:
                assert not accepted, msg
            else:
                assert accepted, msg
            try:
                quick += wire._fits(msg, wire._SHAPES[msg["type"]], 1 if deep else None)
            except ValidationError:
                pass
    assert quick > 1000  # the quick path is the one taken by messages that fit
