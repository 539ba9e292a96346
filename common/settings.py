"""Provides settings: the typed fields of an experiment's sections, each with its default, its
check and one line of documentation, and the building of a section from a TOML table.

A section is a frozen dataclass whose fields are made with `spec`. The core's sections are in
`experiment`; a controller kind declares the sections it owns (``sections = {"gait": GaitSection}``),
and a strategy or a fitness its own keys of ``[evolution]`` or ``[fitness]`` as a ``Settings``
dataclass (`STRATEGY_SETTINGS`, a fitness' ``settings`` attribute). A plug-in does the same with
its own, and the experiment's schema is what the registries hold.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Callable, Iterator, Mapping

from .errors import ConfigError
from .plugins import Registry


class _Bad(Exception):
    """Raised by a check with the text of what is allowed."""


Check = Callable[[Any], Any]


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def choice(*options: str) -> Check:
    def check(v: Any) -> str:
        if v not in options:
            raise _Bad("one of " + ", ".join(repr(o) for o in options))
        return v
    return check


def text() -> Check:
    def check(v: Any) -> str:
        if not isinstance(v, str):
            raise _Bad("a string")
        return v
    return check


def integer(lo: int, hi: int | None = None) -> Check:
    allowed = f"an integer from {lo} to {hi}" if hi is not None else f"an integer >= {lo}"

    def check(v: Any) -> int:
        if not isinstance(v, int) or isinstance(v, bool) or v < lo or (hi is not None and v > hi):
            raise _Bad(allowed)
        return v
    return check


def number(lo: float, hi: float | None = None, lo_open: bool = False) -> Check:
    low = f"> {lo}" if lo_open else f">= {lo}"
    allowed = f"a number {low} and <= {hi}" if hi is not None else f"a number {low}"

    def check(v: Any) -> float:
        if not _is_number(v) or not math.isfinite(v):
            raise _Bad(allowed)
        if (v <= lo if lo_open else v < lo) or (hi is not None and v > hi):
            raise _Bad(allowed)
        return float(v)
    return check


def boolean() -> Check:
    def check(v: Any) -> bool:
        if not isinstance(v, bool):
            raise _Bad("true or false")
        return v
    return check


def optional(inner: Check) -> Check:
    def check(v: Any) -> Any:
        return None if v is None else inner(v)
    return check


def names(among: tuple[str, ...] | None = None, empty: bool = False) -> Check:
    def check(v: Any) -> tuple[str, ...]:
        if not isinstance(v, (list, tuple)) or not (v or empty) or not all(isinstance(x, str) for x in v):
            raise _Bad("a list of names" if empty else "a non-empty list of names")
        if among is not None and not set(v) <= set(among):
            raise _Bad("a list of names among: " + ", ".join(among))
        if len(set(v)) != len(v):
            raise _Bad("a list of names without repetitions")
        return tuple(v)
    return check


def counts(lo: int, hi: int) -> Check:
    """A non-empty list of integers from lo to hi."""
    def check(v: Any) -> tuple[int, ...]:
        if (not isinstance(v, (list, tuple)) or not v
                or not all(isinstance(x, int) and not isinstance(x, bool) and lo <= x <= hi for x in v)):
            raise _Bad(f"a non-empty list of integers from {lo} to {hi}")
        return tuple(v)
    return check


def numbers(lo: float, hi: float) -> Check:
    def check(v: Any) -> tuple[float, ...]:
        if not isinstance(v, (list, tuple)) or not v:
            raise _Bad(f"a non-empty list of numbers from {lo} to {hi}")
        one = number(lo, hi)
        try:
            return tuple(one(x) for x in v)
        except _Bad:
            raise _Bad(f"a non-empty list of numbers from {lo} to {hi}") from None
    return check


def optional_numbers(lo: float, hi: float) -> Check:
    """A list of numbers, possibly empty."""
    many = numbers(lo, hi)

    def check(v: Any) -> tuple[float, ...]:
        if isinstance(v, (list, tuple)) and not v:
            return ()
        try:
            return many(v)
        except _Bad:
            raise _Bad(f"a list of numbers from {lo} to {hi} (or [])") from None
    return check


def interval() -> Check:
    def check(v: Any) -> tuple[float, float]:
        if (
            not isinstance(v, (list, tuple))
            or len(v) != 2
            or not all(_is_number(x) and math.isfinite(x) for x in v)
            or not v[0] < v[1]
            or not math.isfinite(float(v[1]) - float(v[0]))  # a span that overflows breaks sampling
        ):
            raise _Bad("a list [min, max] of two finite numbers with min < max and a finite span")
        return (float(v[0]), float(v[1]))
    return check


def spec(default: Any, check: Check, doc: str) -> Any:
    """A section field: its default, its check and one line of documentation."""
    return field(default=default, metadata={"check": check, "doc": doc})


def keys(cls: type | None) -> tuple[str, ...]:
    """The TOML keys of a settings dataclass (none for None)."""
    return () if cls is None else tuple(f.name for f in fields(cls) if "check" in f.metadata)


def default_of(cls: type, key: str) -> Any:
    f = next(f for f in fields(cls) if f.name == key)
    return f.default if f.default is not MISSING else f.default_factory()  # type: ignore[misc]


def build(cls: type, table: Mapping[str, Any], prefix: str, source: str = "", **extra: Any) -> Any:
    """``cls`` from a TOML table, every value checked.

    Raises:
        ConfigError: an unknown key (the known ones listed) or a value its check refuses.
    """
    known = {f.name: f for f in fields(cls) if "check" in f.metadata}
    values = {}
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{prefix}.{key}", value, "a known key: " + ", ".join(known), source)
        values[key] = check(known[key], value, f"{prefix}.{key}", source)
    return cls(**values, **extra)


def check(f: Any, value: Any, name: str, source: str = "") -> Any:
    try:
        return f.metadata["check"](value)
    except _Bad as bad:
        raise ConfigError(name, value, str(bad), source) from None


def build_keyed(cls: type, table: Mapping[str, Any], prefix: str, key: str, settings_of: Callable[[str], type | None],
                every: Mapping[str, type | None], what: str, source: str = "") -> Any:
    """A section whose keys are the core's (``cls``) and those of the plug-in its ``key`` names
    (``settings_of(name)``: a strategy's of ``[evolution]``, a fitness' of ``[fitness]``), the
    latter in the section's ``settings`` field. A key of another plug-in at its default is
    dropped: a run directory written before the plug-ins owned their settings holds them all.

    Raises:
        ConfigError: a key of another plug-in set to another value than its default, an unknown
            key, or a value its check refuses.
    """
    core = set(keys(cls))
    chosen = table.get(key, default_of(cls, key))
    own = settings_of(chosen) if isinstance(chosen, str) else None
    mine, rest = {}, {}
    for k, v in table.items():
        (rest if k not in core else mine)[k] = v
    own_keys = set(keys(own))
    given = {}
    for k, v in rest.items():
        if k in own_keys:
            given[k] = v
            continue
        others = [n for n, s in every.items() if s is not None and k in keys(s)]
        if not others:
            raise ConfigError(f"{prefix}.{k}", v, "a known key: " + ", ".join([*keys(cls), *keys(own)]), source)
        f = next(f for f in fields(every[others[0]]) if f.name == k)
        try:
            at_default = f.metadata["check"](v) == default_of(every[others[0]], k)
        except _Bad:
            at_default = False
        if not at_default:
            raise ConfigError(f"{prefix}.{k}", v, f"unset: a setting of {what} {', '.join(others)}, not of {chosen} "
                              f"(its own: {', '.join(sorted(own_keys)) or 'none'})", source)
    settings = None if own is None else build(own, given, prefix, source)
    return build(cls, mine, prefix, source, settings=settings)


def flat(section: Any) -> dict[str, Any]:
    """A section's values by TOML key, its plug-in's settings among them (what a file holds)."""
    out = {k: getattr(section, k) for k in keys(type(section))}
    settings = getattr(section, "settings", None)
    if settings is not None:
        out.update({k: getattr(settings, k) for k in keys(type(settings))})
    return out


def rows(cls: type, prefix: str) -> Iterator[tuple[str, Any, str]]:
    """(field, default, documentation) of each key of a settings dataclass."""
    for f in fields(cls):
        if "check" in f.metadata:
            yield f"{prefix}.{f.name}", default_of(cls, f.name), f.metadata["doc"]


@dataclass(frozen=True)
class ESSettings:
    offspring: int = spec(100, integer(1, 100_000), "lambda, offspring per generation (the parents: rows x cols)")
    mix: int = spec(2, integer(1, 1000), "rho, parents recombined into each offspring")
    selection: str = spec("plus", choice("plus", "comma"), "the next parents from parents and offspring, or offspring only")
    tau: float = spec(1.0, number(0.0, 10.0), "step sizes change by exp(tau N(0, 1)) per generation")
    initial_sigma: float = spec(1.0, number(0.0, 1e6, lo_open=True), "every parameter's first step size")


@dataclass(frozen=True)
class AFPOSettings:
    objectives: tuple[str, ...] = spec((), names(empty=True),
                                       "result components to maximise on the Pareto fronts (none: age and fitness)")


@dataclass(frozen=True)
class MapElitesSettings:
    bins: tuple[int, ...] = spec((10,), counts(1, 1000), "archive cells per descriptor dimension (one number: each)")
    cvt_cells: int = spec(1000, integer(2, 100_000), "over more than 3 descriptor dimensions: the CVT archive's cells")
    min_upright_s: float = spec(0.0, number(0.0, 3600.0),
                                "a result that ended before this time is not filed (a minimal criterion)")


# The [evolution] keys of each strategy beyond those every strategy has. The shipped strategies'
# are here, in the core, because a worker validates the experiments it evaluates whole without
# the server's code; a plug-in strategy adds its own (``STRATEGY_SETTINGS["name"] = Settings``).
STRATEGY_SETTINGS: Registry[type] = Registry("evolution.strategy", {
    "es": ESSettings, "afpo": AFPOSettings, "map-elites": MapElitesSettings})
