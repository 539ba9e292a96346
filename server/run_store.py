"""Provides the run directory: what a run leaves on disk for people and other tools (SPEC 6).

``experiment.toml`` (the experiment as run, seed included), ``stats.csv`` (one progress row every
grid-size tournaments: tournaments, evaluations, max and mean fitness, wall time), ``best.json``
(the best individual so far, with its genome), ``bests.jsonl`` (every new best, in order) and
``events.log`` (one line per event), ``control.token`` (the run's control token, mode 0600) and,
for a run that starts from another's population, ``first-population.json``.
"""

from __future__ import annotations

import base64
import gzip
import json
import os
import secrets
import time
from pathlib import Path
from typing import Any

from evofarm.common import plugins
from evofarm.common.errors import ConfigError, ValidationError
from evofarm.common.experiment import Experiment
from evofarm.common.genome import values_text

from .run_stats import StatsFile

CHECKPOINT = "checkpoint.json.gz"
PREVIOUS_CHECKPOINT = "checkpoint.prev.json.gz"
CHECKPOINT_VERSION = 3  # 3: cells as `individual_record`s; 2 (values as text at the top) and 1 (lists) are read
READABLE_CHECKPOINTS = (1, 2, 3)
CONTROL_TOKEN = "control.token"
FIRST_POPULATION = "first-population.json"


def write_atomic(path: Path, text: str) -> None:
    """Writes a whole file so that readers see the old or the new one, never half of one."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class RunStore:
    """One run's directory."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.stats = StatsFile(self.path / "stats.csv")  # the progress rows
        self._lock_fd: int | None = None

    def lock(self) -> None:
        """Holds the directory for this process until it exits: a second server on the same run
        would append to the same journal, and the run could never be resumed again.

        Raises:
            ConfigError: another process holds it (its pid is in the lock file).
        """
        import fcntl

        fd = os.open(self.path / "lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise ConfigError("RUN_DIR", str(self.path),
                              f"a run directory no other server is running on (process {holder} is)") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._lock_fd = fd

    @property
    def experiment_file(self) -> Path:
        return self.path / "experiment.toml"

    @property
    def plugins_file(self) -> Path:
        return self.path / "plugins.json"

    def plugins(self) -> list[str]:
        """The plug-in modules loaded when the run was made (none for a run of an older evofarm)."""
        try:
            found = json.loads(self.plugins_file.read_text())
        except (OSError, ValueError):
            return []
        return [m for m in found if isinstance(m, str)] if isinstance(found, list) else []

    def exists(self) -> bool:
        return self.experiment_file.is_file()

    def create(self, experiment: Experiment) -> None:
        """Makes the directory with the experiment copy; refuses to overwrite another run."""
        if self.exists():
            raise ConfigError("--run-dir", str(self.path), "a directory that holds no other run (it holds one)")
        self.path.mkdir(parents=True, exist_ok=True)
        write_atomic(self.experiment_file, experiment.to_toml())
        write_atomic(self.plugins_file, json.dumps(sorted(set(plugins.MODULES))) + "\n")
        self.stats.create()

    @property
    def journal_path(self) -> Path:
        return self.path / "journal.bin"

    @property
    def first_population_file(self) -> Path:
        return self.path / FIRST_POPULATION

    def write_first_population(self, genomes: list, source: str, source_steps: int) -> None:
        """Keeps the genomes a run starts from (``evolution.init = "run"``), so that the run
        directory alone rebuilds the run, whatever becomes of the run they came from."""
        write_atomic(self.first_population_file, json.dumps({
            "source": source, "source_steps": source_steps,
            "genomes": [{"layout": g.layout, "values": values_text(g.values)} for g in genomes]}) + "\n")

    def first_population(self, template) -> list:
        """The genomes of `write_first_population`, checked against the run's layout.

        Raises:
            ConfigError: the file is missing or damaged.
        """
        path = self.first_population_file
        try:
            data = json.loads(path.read_text())
            return [template.from_wire({"layout": g["layout"], "values": base64.b64decode(g["values"], validate=True)})
                    for g in data["genomes"]]
        except (OSError, ValueError, KeyError, TypeError, ValidationError) as err:
            raise ConfigError(FIRST_POPULATION, str(path), f"the run's first population, readable ({err})") from None

    def best(self, record: dict[str, Any]) -> None:
        """Writes best.json (an `individual_record`). The journal is the truth: the server writes
        this file at most once a second and at checkpoints, and a resumed run writes it again."""
        write_atomic(self.path / "best.json", json.dumps(record, indent=1) + "\n")

    def new_best(self, record: dict[str, Any]) -> None:
        """Appends a new best to bests.jsonl, the history of bests (one line each, no fsync)."""
        with open(self.path / "bests.jsonl", "a") as f:
            f.write(json.dumps(record) + "\n")

    @property
    def token_file(self) -> Path:
        return self.path / CONTROL_TOKEN

    def control_token(self) -> str:
        """The run's control token (pause, resume, drain, checkpoint, stop), made on first use and
        readable by the run's owner only: who may read the run directory may steer the run."""
        path = self.token_file
        if path.is_file():
            token = path.read_text().strip()
            if token:
                os.chmod(path, 0o600)
                return token
        token = secrets.token_hex(24)  # hex: never a leading '-', which `--token VALUE` would take for an option
        fd = os.open(path.with_name(path.name + ".tmp"), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(token + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(path.with_name(path.name + ".tmp"), path)
        return token

    def write_checkpoint(self, state: dict) -> None:
        """Writes the state compressed and atomically; the previous checkpoint is kept as a fallback."""
        self.write_encoded_checkpoint(encode_checkpoint(state))

    def write_encoded_checkpoint(self, encoded: bytes) -> None:
        """Writes `encode_checkpoint` output. The server calls it on a thread of its own: the
        compression and the fsyncs release the GIL (for a 32x32 grid they took ~150 ms)."""
        # Level 1: a fifth of level 6's time for ~20 % more bytes (`bench_farm checkpoint RUN_DIR`).
        data = gzip.compress(encoded, compresslevel=1)
        tmp = self.path / (CHECKPOINT + ".tmp")
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        current = self.path / CHECKPOINT
        if current.exists():
            os.replace(current, self.path / PREVIOUS_CHECKPOINT)
        os.replace(tmp, current)
        dir_fd = os.open(self.path, os.O_RDONLY)
        try:
            os.fsync(dir_fd)  # the renames themselves survive a crash
        finally:
            os.close(dir_fd)

    def checkpoints(self) -> list[tuple[str, dict | None, str | None]]:
        """(file name, state or None, problem or None) of the checkpoints, newest first."""
        out = []
        for name in (CHECKPOINT, PREVIOUS_CHECKPOINT):
            path = self.path / name
            if not path.exists():
                continue
            try:
                state = json.loads(gzip.decompress(path.read_bytes()))
                if state.get("version") not in READABLE_CHECKPOINTS:
                    raise ValueError(f"version {state.get('version')!r}")
                out.append((name, state, None))
            except Exception as err:  # truncated, not gzip, not JSON: all mean "do not use"
                out.append((name, None, f"{type(err).__name__}: {err}"))
        return out

    def event(self, *texts: str) -> None:
        """Appends events to events.log, a line each with the time."""
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S")
        with open(self.path / "events.log", "a") as f:
            f.write("".join(f"{stamp} {text}\n" for text in texts))


def encode_checkpoint(state: dict) -> bytes:
    """A checkpoint's JSON: a snapshot of ``state`` when called. (Encoding it on another thread
    would not spare the server's: one `json.dumps` call holds the GIL throughout, and encoding
    in pieces kept the server's thread waiting for the GIL longer, measured.)"""
    return json.dumps({"version": CHECKPOINT_VERSION, **state}).encode()

