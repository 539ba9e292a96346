"""Provides the farm's wire format: msgpack maps of plain types, validated on receipt.

Every message is a map with ``v`` (the protocol version) and ``type``; `SCHEMAS` lists each
type's fields. `decode` refuses anything else with a `ValidationError` before it can touch
state: wrong size, not msgpack, an extension type, not a map, another version, an unknown type,
a missing or extra field, a wrong type, a non-finite number, an over-long string or list.
No pickle anywhere; genomes travel as ``{"layout": str, "values": bytes}`` (little-endian
float64, checked against the layout by `GenomeTemplate.from_wire`).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from typing import Any

import msgpack

from .errors import ValidationError

PROTOCOL = 3  # 3: pings carry a token of a lease, pongs a proof; 2: batches (lists); 1: one per message
MAX_MESSAGE = 1 << 20  # bytes; a 16/10/10 genome is ~6 KB
MAX_TEXT = 1 << 16  # characters of one string (an experiment's TOML fits)
MAX_ITEMS = 100_000  # entries of one list or map
MAX_BATCH = 64  # tasks, results or acknowledgements in one message
MAX_NAME = 300  # characters of a worker's or host's name (log lines, events and statuses carry them)
STATUS_WORKERS = 500  # workers one status carries, a page (~350 KB with the longest names: under MAX_MESSAGE)

# field -> (kind, required). Kinds: str, name (a str of 1 to MAX_NAME characters), int, num
# (finite float or int), bool, map, list, any, and "maps": a list of at most MAX_BATCH maps, each
# checked against ITEMS[field].
ITEMS: dict[str, dict[str, tuple[str, bool]]] = {
    "tasks": {"task_id": ("int", True), "lease": ("str", True), "individual": ("int", True), "genome": ("map", True)},
    "results": {
        "task_id": ("int", True), "lease": ("str", True),
        "outcome": ("str", True),  # "result", "failed" or "released"
        "fitness": ("num", False), "components": ("map", False), "reason": ("str", False), "eval_s": ("num", False),
    },
    "acks": {"task_id": ("int", True), "status": ("str", True)},
}
# What one result may carry, so that no result can make the farm's sums overflow or its status
# outgrow the wire cap: |fitness| at most FITNESS_LIMIT (no fitness here comes near), an
# evaluation time up to EVAL_S_LIMIT, components of at most COMPONENTS_BYTES encoded.
FITNESS_LIMIT = 1e12
EVAL_S_LIMIT = 1e6
COMPONENTS_BYTES = 4096


def result_problem(result: dict[str, Any]) -> str | None:
    """What is wrong with a reported result's values (its shape is checked with its message), or
    None: a fitness out of `FITNESS_LIMIT`, an evaluation time out of [0, `EVAL_S_LIMIT`],
    components bigger than `COMPONENTS_BYTES`."""
    fitness = result.get("fitness")
    if fitness is not None and abs(fitness) > FITNESS_LIMIT:
        return f"fitness {fitness:.4g} is beyond +-{FITNESS_LIMIT:g}"
    eval_s = result.get("eval_s")
    if eval_s is not None and not 0.0 <= eval_s <= EVAL_S_LIMIT:
        return f"eval_s {eval_s:.4g} is outside [0, {EVAL_S_LIMIT:g}]"
    components = result.get("components")
    if components and len(msgpack.packb(components, use_bin_type=True)) > COMPONENTS_BYTES:
        return f"components of more than {COMPONENTS_BYTES} bytes"
    return None


SCHEMAS: dict[str, dict[str, tuple[str, bool]]] = {
    # worker -> server, on evofarm/<farm>/task
    "get_task": {"worker": ("name", True), "host": ("name", True), "wait_s": ("num", False),
                 "count": ("int", False),  # tasks wanted, 1..MAX_BATCH (default 1)
                 "evaluation": ("int", False)},  # the worker's evaluation version (common/versions.py)
    # server -> worker replies
    "tasks": {"farm": ("str", True), "experiment": ("str", True), "tasks": ("maps", True),
              "hold": ("int", False)},  # tasks the worker may hold at a time (its share of the grid)
    "none": {},
    "done": {"reason": ("str", True)},
    "error": {"error": ("str", True)},
    # worker -> server, on evofarm/<farm>/result
    "report": {"worker": ("name", True), "host": ("name", True), "results": ("maps", True),
               "next": ("int", False)},  # tasks wanted in return, 0..MAX_BATCH (default 0)
    "ack": {"acks": ("maps", True)},
    # server -> worker on evofarm/<farm>/ping/<worker>, and its reply
    "ping": {"farm": ("str", True), "token": ("str", True)},  # ping_token of a lease the worker holds
    "pong": {
        "worker": ("name", True), "host": ("name", True), "task_id": ("int", False), "frame": ("int", True),
        "farm": ("str", False), "proof": ("str", True),  # pong_proof of that lease
    },
    # anyone -> server
    "get_experiment": {"hash": ("str", True)},
    "experiment": {"hash": ("str", True), "toml": ("str", True)},
    "get_status": {"events_after": ("int", False),
                   "workers_from": ("int", False)},  # the first worker of the page wanted (default 0)
    # server -> anyone: the status reply, and the state feed on evofarm/<farm>/state
    "status": {"status": ("map", True)},
    # operator -> server, on evofarm/<farm>/control
    "control": {"action": ("str", True), "token": ("str", True), "host": ("str", False)},
    "control_ok": {"action": ("str", True), "message": ("str", True)},
}
CONTROL_ACTIONS = ("pause", "resume", "drain", "undrain", "checkpoint", "stop")
REPORT_OUTCOMES = ("result", "failed", "released")


def ping_token(lease: str) -> str:
    """What a ping carries of a lease token: a hash, so that a client that reads pings (any
    queryable on the ping keys gets them) learns nothing it could report a result with."""
    return hashlib.blake2b(lease.encode(), digest_size=8, person=b"evofarm-ping").hexdigest()


def pong_proof(lease: str) -> str:
    """What a pong carries: another hash of the lease token, which only its holder (and the
    server) can make, so that nobody else keeps a lease alive by answering its pings."""
    return hashlib.blake2b(lease.encode(), digest_size=8, person=b"evofarm-pong").hexdigest()


def encode(kind: str, deep: bool = True, **fields: Any) -> bytes:
    """Packs a message of a known type (checked against its schema, so we never send garbage).

    ``deep=False`` checks the fields but not every nested value: for the server's hot replies,
    whose nested values (a genome from its own population) it made and checked itself.
    """
    msg = {"v": PROTOCOL, "type": kind, **fields}
    _check(msg, deep)
    return msgpack.packb(msg, use_bin_type=True)


def _no_ext(code: int, data: bytes) -> Any:
    raise ValidationError(f"msgpack extension type {code} is not allowed")


def decode(data: bytes | None, expect: tuple[str, ...] | str | None = None) -> dict[str, Any]:
    """Unpacks and validates a message.

    Args:
        data: the payload.
        expect: the type(s) acceptable here; None accepts any known type.

    Raises:
        ValidationError: with what is wrong, in one line.
    """
    if data is None:
        raise ValidationError("empty message")
    if len(data) > MAX_MESSAGE:
        raise ValidationError(f"message of {len(data)} bytes is over the {MAX_MESSAGE}-byte cap")
    try:
        msg = msgpack.unpackb(
            data, raw=False, strict_map_key=True, ext_hook=_no_ext, use_list=True,
            max_str_len=MAX_TEXT, max_bin_len=MAX_MESSAGE, max_array_len=MAX_ITEMS, max_map_len=MAX_ITEMS,
        )
    except ValidationError:
        raise
    except Exception as err:  # msgpack raises several types for malformed input
        raise ValidationError(f"not a msgpack message ({type(err).__name__}: {err})") from None
    _check(msg)
    if expect is not None:
        allowed = (expect,) if isinstance(expect, str) else expect
        if msg["type"] not in allowed:
            raise ValidationError(f"message type {msg['type']!r} is not one of {', '.join(allowed)} here")
    return msg


def _check(msg: Any, deep: bool = True) -> None:
    if not isinstance(msg, dict):
        raise ValidationError(f"message must be a map, got {type(msg).__name__}")
    if msg.get("v") != PROTOCOL:
        raise ValidationError(f"protocol version {msg.get('v')!r} is not {PROTOCOL}")
    kind = msg.get("type")
    schema = SCHEMAS.get(kind) if isinstance(kind, str) else None
    if schema is None:
        raise ValidationError(f"unknown message type {kind!r}")
    depth = 1 if deep else None
    if not _fits(msg, _SHAPES[kind], depth):
        _check_fields(kind, msg, schema, ("v", "type"), depth)


_NESTED = frozenset(("map", "list", "any"))  # kinds whose type check does not look inside
_EXACT = {"str": (str,), "name": (str,), "int": (int,), "num": (int, float), "bool": (bool,), "map": (dict,), "list": (list,)}


@dataclass(frozen=True)
class _Shape:
    """A schema as `_fits` reads it: the names allowed and required, and per field its exact
    types (None: any), whether its value is walked, and the shape of its items ("maps")."""

    allowed: frozenset
    required: frozenset
    fields: dict[str, tuple[tuple | None, bool, "_Shape | None", int | None]]


def _shape(schema: dict[str, tuple[str, bool]], extra: tuple = ()) -> _Shape:
    fields = {name: (None if kind == "maps" else _EXACT.get(kind), kind in _NESTED,
                     _shape(ITEMS[name]) if kind == "maps" else None, MAX_NAME if kind == "name" else None)
              for name, (kind, _) in schema.items()}
    return _Shape(frozenset(schema) | frozenset(extra), frozenset(n for n, (_, req) in schema.items() if req), fields)


def _fits(msg: dict[str, Any], shape: _Shape, depth: int | None) -> bool:
    """Whether a message fits its schema, the quick way: set operations and exact types (what
    msgpack makes). False sends it to `_check_fields`, which says what is wrong (or accepts
    what only it does: subclasses of the types). Nested values are walked here as there."""
    keys = msg.keys()
    if not (keys <= shape.allowed and shape.required <= keys):
        return False
    for name, value in msg.items():
        spec = shape.fields.get(name)
        if spec is None:  # "v" and "type", checked before
            continue
        types, nested, items, longest = spec
        t = type(value)
        if items is not None:
            if t is not list or len(value) > MAX_BATCH:
                return False
            inner = None if depth is None else depth + 2  # the list, then each map
            for item in value:
                if type(item) is not dict or not _fits(item, items, inner):
                    return False
        elif types is not None and t not in types or t is float and not math.isfinite(value):
            return False
        elif longest is not None and not 0 < len(value) <= longest:
            return False
        elif nested and depth is not None:
            _check_item(value, depth - 1)
    return True


def _check_fields(where: str, msg: dict[str, Any], schema: dict[str, tuple[str, bool]], extra: tuple = (),
                  depth: int | None = None) -> None:
    """The fields against their schema, one by one, saying what is wrong; with a ``depth`` (the
    fields' nesting level), the values of nested kinds are walked too. A field of a scalar kind
    is plain once checked, so only those are: a report's results are looked at once, not twice."""
    for name in msg:
        if name not in schema and name not in extra:
            raise ValidationError(f"{where}: unknown field {name!r}")
    for name, (field_kind, required) in schema.items():
        if name not in msg:
            if required:
                raise ValidationError(f"{where}: missing field {name!r}")
            continue
        value = msg[name]
        if field_kind == "maps":
            if not isinstance(value, list) or len(value) > MAX_BATCH:
                raise ValidationError(f"{where}.{name}: expected a list of at most {MAX_BATCH} maps, "
                                      f"got {_describe(value)}")
            items = ITEMS[name]
            inner = None if depth is None else depth + 2  # the list, then each map
            for i, item in enumerate(value):
                if not isinstance(item, dict):
                    raise ValidationError(f"{where}.{name}[{i}]: expected map, got {_describe(item)}")
                _check_fields(f"{where}.{name}[{i}]", item, items, (), inner)
        elif not _is(field_kind, value):
            want = f"a name of 1 to {MAX_NAME} characters" if field_kind == "name" else field_kind
            raise ValidationError(f"{where}.{name}: expected {want}, got {_describe(value)}")
        elif depth is not None and field_kind in _NESTED:
            _check_item(value, depth - 1)


def _is(kind: str, v: Any) -> bool:
    if kind == "str":
        return isinstance(v, str)
    if kind == "name":
        return isinstance(v, str) and 0 < len(v) <= MAX_NAME
    if kind == "int":
        return isinstance(v, int) and not isinstance(v, bool)
    if kind == "num":
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if kind == "bool":
        return isinstance(v, bool)
    if kind == "map":
        return isinstance(v, dict)
    if kind == "list":
        return isinstance(v, list)
    return True


_SCALARS = frozenset((str, int, bool, bytes, type(None)))  # plain, and need no look inside


def _check_plain(v: Any, depth: int) -> None:
    """Nested values: plain types only, finite floats, bounded depth."""
    if depth > 8:
        raise ValidationError("message nests too deeply")
    t = type(v)
    if t is float:
        if not math.isfinite(v):
            raise ValidationError("message holds a non-finite number")
        return
    if t is list and v and set(map(type, v)) == {float}:
        # A list of floats: one pass in C. A finite sum proves every element finite; only an
        # infinite or NaN sum (or an overflow of huge finite values) needs the element-by-element look.
        if not math.isfinite(math.fsum(v)) and not all(map(math.isfinite, v)):
            raise ValidationError("message holds a non-finite number")
        return
    if isinstance(v, dict):
        for k, x in v.items():
            if not isinstance(k, str):
                raise ValidationError("message map keys must be strings")
            _check_item(x, depth)
    elif isinstance(v, list):
        for x in v:
            _check_item(x, depth)
    elif t not in _SCALARS and not isinstance(v, (str, int, float, bool, bytes)):
        raise ValidationError(f"message holds a {type(v).__name__}")


def _check_item(x: Any, depth: int) -> None:
    """One entry of a map or list: scalars here (most entries are), the rest one level down."""
    t = type(x)
    if t is float:
        if not math.isfinite(x):
            raise ValidationError("message holds a non-finite number")
    elif t not in _SCALARS:
        _check_plain(x, depth + 1)


def _describe(v: Any) -> str:
    if isinstance(v, (str, bytes)) and len(v) > 40:  # a 64 Ki-character string is not repeated into the log
        return f"{type(v).__name__} of {len(v)} characters {repr(v[:40])}..."
    return f"{type(v).__name__} {repr(v)[:40]}"


_SHAPES = {kind: _shape(schema, ("v", "type")) for kind, schema in SCHEMAS.items()}


# ---- the status object (the `status` reply and the state feed) ----------------------------------
# A spec is a kind of `_is` ("str", "int", "num", "bool", "map"), ("?", spec) for the spec or
# None, ("list", spec) for a list of it, ("tuple", (spec, ...)) for a list of exactly those, or a
# dict of field -> spec (every field required, and no other). Readers (dashboards) check a status whole
# before they show it: a message that fits the map-of-plain-types rule can still lack a field.
_OPT_INT, _OPT_NUM = ("?", "int"), ("?", "num")
STATUS: dict[str, Any] = {
    "farm": "str", "experiment": "str", "evaluations": "int", "tournaments": "int", "unit": "str", "pending": "int",
    "in_flight": "int", "paused": "bool", "drained": ("list", "str"), "finished": ("?", "str"), "elapsed_s": "num",
    "stop": {"tournaments": _OPT_INT, "evaluations": _OPT_INT, "wall_time_s": _OPT_NUM, "fitness": _OPT_NUM},
    "workers": ("list", {"id": "str", "host": "str", "state": "str", "last_pong_s": _OPT_NUM, "evaluations": "int",
                         "task_id": _OPT_INT, "frame": "int", "mean_eval_s": _OPT_NUM}),
    "workers_from": "int", "workers_total": "int",  # the workers are a page: these, of that many
    "best": ("?", {"id": "int", "fitness": _OPT_NUM}),
    "grid": ("list", ("list", _OPT_NUM)),
    "rows": "int", "cols": "int",  # the grid's shape; a "list" layout shows the cells as a list
    "cells": ("list", {"id": "int", "state": "str", "fitness": _OPT_NUM, "parents": ("list", "int"), "born": "int",
                       "details": ("?", "map"), "view?": "map"}),  # view: the strategy's own columns
    "last_window": ("?", ("list", "int")),
    "history": ("list", ("tuple", (_OPT_NUM,) * 4)),
    "events": ("list", ("tuple", ("int", "num", "str"))),
    "event_count": "int",
    "counters": "map",
}
# The server adds these to the feed and the reply: its session (events are numbered per
# session), why its journal cannot be written (None while it can), and how the strategy's
# population is shown ("grid" or "list"; absent from servers before it: a grid).
# A strategy with an archive of elites (map-elites) adds it: the best fitness of each cell over the
# first two descriptor dimensions (None: empty), their names and ranges, and its counts.
ARCHIVE = {"grid": ("list", ("list", _OPT_NUM)), "dims": ("list", ("tuple", ("str", "num", "num"))),
           "elites": "int", "cells": "int", "coverage": "num", "qd_score": "num"}
# A farm that audits results (`Scheduler.audit`) says so, with the results held for an audit and the
# workers an audit outvoted (the first 100).
AUDIT = {"on": "bool", "held": "int", "untrusted": ("list", "str")}
STATUS_OPTIONAL = {"server_session": "str", "journal_error": ("?", "str"), "layout": "str", "archive": ARCHIVE,
                   "audit": AUDIT}


def check_status(status: Any) -> None:
    """Checks a status object against `STATUS`, and that its grid is whole: as many cells as
    rows x cols, a last window inside them.

    Raises:
        ValidationError: what is missing or wrong, in one line.
    """
    _check_spec("status", status, {**STATUS, **{f"{k}?": v for k, v in STATUS_OPTIONAL.items()}})
    if status["rows"] < 1 or status["cols"] < 1 or len(status["cells"]) != status["rows"] * status["cols"]:
        raise ValidationError(f"status: {len(status['cells'])} cells for a {status['rows']}x{status['cols']} grid")
    if any(not 0 <= i < len(status["cells"]) for i in status["last_window"] or ()):
        raise ValidationError("status.last_window: a cell outside the grid")
    archive = status.get("archive")
    if archive is not None:
        grid = archive["grid"]
        if not grid or len({len(row) for row in grid}) != 1 or not grid[0] or not 1 <= len(archive["dims"]) <= 2:
            raise ValidationError("status.archive: a grid of equal rows over one or two dimensions")
        if any(not (math.isfinite(lo) and math.isfinite(hi) and lo < hi) for _, lo, hi in archive["dims"]):
            raise ValidationError("status.archive.dims: each range finite, its low end below its high")
        if any(v is not None and not math.isfinite(v) for row in grid for v in row):
            raise ValidationError("status.archive.grid: a fitness that is not finite")


def _check_spec(where: str, v: Any, spec: Any) -> None:
    if isinstance(spec, str):
        if not _is(spec, v):
            raise ValidationError(f"{where}: expected {spec}, got {_describe(v)}")
    elif isinstance(spec, dict):
        if not isinstance(v, dict):
            raise ValidationError(f"{where}: expected map, got {_describe(v)}")
        names = {k.rstrip("?") for k in spec}
        for k in v:
            if k not in names:
                raise ValidationError(f"{where}: unknown field {k!r}")
        for k, inner in spec.items():
            name = k.rstrip("?")
            if name in v:
                _check_spec(f"{where}.{name}", v[name], inner)
            elif not k.endswith("?"):
                raise ValidationError(f"{where}: missing field {name!r}")
    elif spec[0] == "?":
        if v is not None:
            _check_spec(where, v, spec[1])
    elif spec[0] == "list":
        if not isinstance(v, list):
            raise ValidationError(f"{where}: expected a list, got {_describe(v)}")
        for i, x in enumerate(v):
            _check_spec(f"{where}[{i}]", x, spec[1])
    else:  # ("tuple", (spec, ...))
        if not isinstance(v, list) or len(v) != len(spec[1]):
            raise ValidationError(f"{where}: expected a list of {len(spec[1])}, got {_describe(v)}")
        for i, (x, inner) in enumerate(zip(v, spec[1])):
            _check_spec(f"{where}[{i}]", x, inner)
