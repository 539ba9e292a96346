"""Provides the study file: experiments, replicates, the stop condition of each run, how many
runs go at once, the columns to compare and the behaviours to count.

    name = "smoke"                  # farm names are <name>-<experiment>-s<seed>
    replicates = 2                  # seeds 1..2 (or seeds = [3, 5])
    concurrent = 2                  # runs at once (default: enough to keep the workers busy)
    compare = ["f_r"]               # optional: columns of runs.csv tested as best fitness is
    [stop]                          # each run's: evaluations and/or tournaments (the strategy's steps)
    evaluations = 150
    [[experiments]]
    name = "e16"                    # a label for the tables (default: the preset's name)
    preset = "darwin-e16"           # or file = "my.toml", relative to the study file
    [[experiments]]
    name = "e16-f5-after"
    preset = "darwin-e16-f5"
    from = "e16"                    # optional: each seed's run starts from e16's last population
                                    # once that run has finished (incremental evolution)
    [groups]                        # optional: experiments pooled for the tables and tests
    "H0-H3" = ["e12", "e13", "e14"]
    [behaviours.walks]              # the seed's walking (the default when no behaviour is named)
    oscillating = true
    locomotion = true
    no_fall = true
    min_distance_m = 1.0
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from evofarm.common.errors import ConfigError

from .behaviours import Behaviour, WALKS

LABEL = re.compile(r"^[A-Za-z0-9_.-]{1,24}$")
COLUMN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,39}$")


@dataclass(frozen=True)
class StudyExperiment:
    name: str
    source: str  # a preset name or a TOML file's path
    after: str | None = None  # the experiment whose run (of the same seed) this one's starts from


@dataclass(frozen=True)
class RunPlan:
    experiment: StudyExperiment
    seed: int
    farm: str


@dataclass(frozen=True)
class Study:
    name: str
    experiments: tuple[StudyExperiment, ...]
    seeds: tuple[int, ...]
    evaluations: int | None
    tournaments: int | None
    concurrent: int | None
    behaviours: tuple[Behaviour, ...] = field(default=(WALKS,))
    groups: tuple[tuple[str, tuple[str, ...]], ...] = ()
    source: str = ""
    compare: tuple[str, ...] = ()  # further columns of the runs' rows tested between experiments

    def runs(self) -> list[RunPlan]:
        """Every run, seed by seed (so a study cut short has each experiment's first seeds)."""
        return [RunPlan(e, s, self.farm(e.name, s)) for s in self.seeds for e in self.experiments]

    def farm(self, experiment: str, seed: int) -> str:
        return f"{self.name}-{experiment}-s{seed}"


def _int(raw: dict, key: str, where: str, source: str, minimum: int = 1) -> int | None:
    v = raw.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise ConfigError(where + key, v, f"a whole number >= {minimum}", source)
    return v


def load_study(path: str | Path) -> Study:
    """Reads and checks a study file; experiments are loaded once here so a mistake in one is
    said before any run starts.

    Raises:
        ConfigError: the field, the value and what is allowed.
    """
    from evofarm.robots import load

    path = Path(path)
    source = str(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError("STUDY", source, "an existing study file (TOML)") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError("STUDY", source, f"valid TOML ({err})") from None
    known = {"name", "description", "replicates", "seeds", "concurrent", "stop", "experiments", "behaviours", "groups",
             "compare"}
    for key in raw:
        if key not in known:
            raise ConfigError(key, raw[key], f"one of {', '.join(sorted(known))}", source)
    name = raw.get("name", path.stem)
    if not isinstance(name, str) or not LABEL.match(name):
        raise ConfigError("name", name, "1-24 letters, digits, '.', '_' or '-'", source)
    if "seeds" in raw:
        seeds = raw["seeds"]
        if (not isinstance(seeds, list) or not seeds or len(set(seeds)) != len(seeds)
                or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds)):
            raise ConfigError("seeds", seeds, "a list of distinct whole numbers >= 0", source)
    else:
        seeds = list(range(1, (_int(raw, "replicates", "", source) or 1) + 1))
    stop = raw.get("stop", {})
    if not isinstance(stop, dict) or set(stop) - {"evaluations", "tournaments"}:
        raise ConfigError("stop", stop, "a table of evaluations and/or tournaments", source)
    evaluations, tournaments = _int(stop, "evaluations", "stop.", source), _int(stop, "tournaments", "stop.", source)
    if evaluations is None and tournaments is None:
        raise ConfigError("stop", stop, "evaluations or tournaments (a study's runs must end)", source)
    experiments = []
    items = raw.get("experiments")
    if not isinstance(items, list) or not items:
        raise ConfigError("experiments", items, "one or more [[experiments]] tables", source)
    for i, item in enumerate(items):
        where = f"experiments[{i}]."
        if (not isinstance(item, dict) or set(item) - {"name", "preset", "file", "from"}
                or ("preset" in item) == ("file" in item)):
            raise ConfigError(f"experiments[{i}]", item, "a table with a preset or a file (and a name, a from)", source)
        spec = item.get("preset") or str((path.parent / item["file"]).resolve())
        label = item.get("name", item.get("preset") or Path(item["file"]).stem)
        if not isinstance(label, str) or not LABEL.match(label):
            raise ConfigError(where + "name", label, "1-24 letters, digits, '.', '_' or '-'", source)
        exp = load(spec)  # refuse a bad experiment now
        after = item.get("from")
        if after is not None:
            earlier = {e.name: e for e in experiments}
            if after not in earlier:
                raise ConfigError(where + "from", after, "the name of an experiment listed before this one", source)
            if load(earlier[after].source).layout != exp.layout:
                raise ConfigError(where + "from", after, "an experiment of the same network and genome", source)
        experiments.append(StudyExperiment(label, spec, after))
    if len({e.name for e in experiments}) != len(experiments):
        raise ConfigError("experiments", [e.name for e in experiments], "distinct names", source)
    behaviours = tuple(Behaviour.from_table(k, v, source) for k, v in raw.get("behaviours", {}).items()) or (WALKS,)
    names = {e.name for e in experiments}
    groups = []
    for label, members in (raw.get("groups") or {}).items():
        if not LABEL.match(label) or label in names:
            raise ConfigError(f"groups.{label}", label, "1-24 letters, digits, '.', '_' or '-', not an experiment's name",
                              source)
        if not isinstance(members, list) or not members or any(m not in names for m in members):
            raise ConfigError(f"groups.{label}", members, f"a list of the study's experiments ({', '.join(sorted(names))})",
                              source)
        groups.append((label, tuple(members)))
    compare = raw.get("compare", [])
    if not isinstance(compare, list) or any(not isinstance(c, str) or not COLUMN.match(c) for c in compare):
        raise ConfigError("compare", compare, "a list of column names of runs.csv (f_r, start_fitness, ...)", source)
    return Study(name, tuple(experiments), tuple(seeds), evaluations, tournaments,
                 _int(raw, "concurrent", "", source), behaviours, tuple(groups), source, tuple(dict.fromkeys(compare)))
