"""Provides the study's supervisor: it starts the runs as farms on one router (its own, or one
it connects to), local workers that serve every farm, the next run as one ends, and writes the
results as each run ends. Its directory holds what it needs to go on after Ctrl-C or kill -9:

    <dir>/study.json      each run's state (waiting, running, finished, failed) and its row
    <dir>/runs/<farm>/    each run's directory (`evofarm server` resumes an unfinished one)
    <dir>/logs/<farm>.log each server's output; logs/router.log, logs/workers.log
    <dir>/runs.csv, summary.md, best_fitness.png, behaviours.png, fitness_curves.png
                          (`evofarm study FILE --report` makes them again from the runs)

Every process it starts gets SIGTERM when it dies (PR_SET_PDEATHSIG), so a killed study leaves
no farm behind; a finished run is never redone, an unfinished one resumes from its directory.
"""

from __future__ import annotations

import csv
import ctypes
import fcntl
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from evofarm.common.errors import EvofarmError
from evofarm.server.run_stats import StatsFile

from .results import curve, run_row
from .spec import Study
from .stats import summary_markdown

POLL_S = 0.5
PROGRESS_S = 10.0
ATTEMPTS = 2  # a run whose server fails is started (resumed) once more, then counted failed


def _die_with_parent() -> None:
    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG = 1


def _evofarm(*args: str, log: Path) -> subprocess.Popen:
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "ab") as out:
        return subprocess.Popen([sys.executable, "-m", "evofarm", *args], stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent, start_new_session=True)


def write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class StudyRun:
    """Runs a study to its end (or to Ctrl-C), resuming what its directory holds."""

    def __init__(self, study: Study, directory: Path, out: TextIO, workers: int = 0, concurrent: int | None = None,
                 listen: list[str] | None = None, connect: list[str] | None = None):
        self.study, self.dir, self.out = study, directory, out
        self.workers = workers
        self.concurrent = concurrent or study.concurrent or max(1, math.ceil(workers / 8)) + 1
        self.listen, self.connect = listen, connect
        self.beyond_loopback = False  # set when its own router listens beyond loopback
        self.plans = {p.farm: p for p in study.runs()}
        self.state_path = directory / "study.json"
        self.state: dict[str, dict[str, Any]] = {}
        self.procs: dict[str, subprocess.Popen] = {}
        self.helpers: list[subprocess.Popen] = []
        self.stop_signal: int | None = None
        self.started = time.monotonic()
        self.at_start: dict[str, int] | None = None  # evaluations and steps when this session began

    # ---- state ---------------------------------------------------------------------------

    def _hold(self) -> None:
        """One supervisor (or report) per study directory: two would write one study.json."""
        self.dir.mkdir(parents=True, exist_ok=True)
        self.lock = open(self.dir / "study.lock", "a+")
        try:
            fcntl.flock(self.lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.lock.close()
            raise EvofarmError(f"the study in {self.dir} is in use by another `evofarm study` (wait for it, "
                               "or stop it with Ctrl-C)") from None

    def _load(self) -> None:
        old = json.loads(self.state_path.read_text()).get("runs", {}) if self.state_path.is_file() else {}
        for farm, plan in self.plans.items():
            entry = old.get(farm, {})
            status = entry.get("state", "waiting")
            if status == "running":
                status = "waiting"  # its server died with the last supervisor: resume it
            self.state[farm] = {"experiment": plan.experiment.name, "seed": plan.seed, "state": status,
                                "attempts": entry.get("attempts", 0), "row": entry.get("row")}

    def _save(self) -> None:
        write_atomic(self.state_path, json.dumps({"study": self.study.name, "runs": self.state}, indent=1))

    def _say(self, text: str) -> None:
        self.out.write(f"{time.strftime('%H:%M:%S')} {text}\n")
        self.out.flush()

    def _count(self, *states: str) -> int:
        return sum(1 for s in self.state.values() if s["state"] in states)

    # ---- processes -------------------------------------------------------------------------

    def _start_helpers(self) -> list[str]:
        """The router (unless connecting to one) and the local workers; the endpoints to use."""
        from evofarm.net.session import client_endpoints, is_loopback

        logs = self.dir / "logs"
        if self.connect:
            endpoints = list(self.connect)
        else:
            listen = self.listen or ["tcp/0.0.0.0:7447"]
            router = _evofarm("router", *[a for ep in listen for a in ("--listen", ep)], log=logs / "router.log")
            self.helpers.append(router)
            endpoints = client_endpoints(listen)
            self.beyond_loopback = not all(map(is_loopback, listen))  # its farms are reached from elsewhere
            time.sleep(0.5)
            if router.poll() is not None:
                raise EvofarmError(f"the study's router exited with {router.returncode}: see {logs / 'router.log'}")
        if self.workers:
            self.helpers.append(_evofarm("worker", "--procs", str(self.workers),
                                         *[a for ep in endpoints for a in ("--connect", ep)], log=logs / "workers.log"))
        return endpoints

    def _start(self, farm: str, endpoints: list[str]) -> None:
        plan, entry = self.plans[farm], self.state[farm]
        run_dir = self.dir / "runs" / farm
        connect = [a for ep in endpoints for a in ("--connect", ep)] + (["--beyond-loopback"] if self.beyond_loopback else [])
        if (run_dir / "experiment.toml").is_file():
            args, verb = [str(run_dir), *connect], "resumed"
        else:
            args = [plan.experiment.source, "--farm", farm, "--run-dir", str(run_dir), "--seed", str(plan.seed), *connect]
            if plan.experiment.after:
                args += ["--from", str(self.dir / "runs" / self._before(plan))]
            if self.study.evaluations:
                args += ["--max-evaluations", str(self.study.evaluations)]
            if self.study.tournaments:
                args += ["--max-tournaments", str(self.study.tournaments)]
            verb = "started"
        self.procs[farm] = _evofarm("server", *args, log=self.dir / "logs" / f"{farm}.log")
        entry["state"] = "running"
        entry["attempts"] += 1
        self._save()
        self._say(f"run {farm} {verb} ({plan.experiment.name}, seed {plan.seed})")

    def _before(self, plan) -> str:
        """The farm of the run a run starts from (its experiment's ``from``, the same seed)."""
        return self.study.farm(plan.experiment.after, plan.seed)

    def _ready(self, farm: str) -> bool:
        """Whether a waiting run can start: the run it starts from, if any, has finished (a run
        whose first stage failed fails too)."""
        plan = self.plans[farm]
        if not plan.experiment.after:
            return True
        before = self.state[self._before(plan)]["state"]
        if before == "failed":
            self.state[farm]["state"] = "failed"
            self._say(f"run {farm} not started: the run it starts from failed")
            self._save()
        return before == "finished"

    def _ended(self, farm: str, code: int) -> None:
        entry, plan = self.state[farm], self.plans[farm]
        del self.procs[farm]
        if self.stop_signal is not None:
            entry["state"] = "waiting"
            return
        if code == 0:
            try:
                row = run_row(self.dir / "runs" / farm, plan.experiment.name, plan.seed, self.study.behaviours)
            except EvofarmError as err:  # a run directory this evofarm cannot read: the run, not the study, fails
                entry["state"] = "failed"
                self._say(f"run {farm} ended but cannot be analysed: {err}")
                self._save()
                return
            entry.update(state="finished", row=row)
            shown = ", ".join(f"{b.name} {'yes' if row[b.name] else 'no'}" for b in self.study.behaviours)
            self._say(f"run {farm} finished: best {row['best_fitness']:.4g} after {row['evaluations']} evaluations, "
                      f"{shown} ({self._count('finished')}/{len(self.state)} done)")
            self.write_results()
        else:
            entry["state"] = "waiting" if entry["attempts"] < ATTEMPTS else "failed"
            self._say(f"run {farm} failed: its server exited with {code} (see logs/{farm}.log)"
                      + ("; starting it once more" if entry["state"] == "waiting" else "; not retried"))
        self._save()

    def _stop_all(self) -> None:
        for proc in [*self.procs.values(), *reversed(self.helpers)]:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 30
        for proc in [*self.procs.values(), *self.helpers]:
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    # ---- progress --------------------------------------------------------------------------

    def _done(self) -> dict[str, list[int]]:
        """Each run's evaluations and steps (tournaments) so far, in the plans' order: a finished
        run's row, the others' last progress row."""
        done: dict[str, list[int]] = {"evaluations": [], "steps": []}
        for farm, entry in self.state.items():
            if entry["row"]:
                evaluations, steps = entry["row"]["evaluations"], entry["row"]["tournaments"]
            else:
                rows = StatsFile(self.dir / "runs" / farm / "stats.csv").rows()  # a line being written is left out
                evaluations, steps = (rows[-1].evaluations, rows[-1].steps) if rows else (0, 0)
            done["evaluations"].append(evaluations)
            done["steps"].append(steps)
        return done

    def _seconds_left(self, done: dict[str, list[int]], elapsed: float) -> float | None:
        """The study's time left at this session's pace, in the unit of each stop (the sooner
        where it has both): what every unended run still has to do over what was done here."""
        ended = [s["state"] in ("finished", "failed") for s in self.state.values()]
        estimates = []
        for unit, stop in (("evaluations", self.study.evaluations), ("steps", self.study.tournaments)):
            if stop is None or elapsed <= 0:
                continue
            here = sum(done[unit]) - self.at_start[unit]
            remaining = sum(max(0, stop - d) for d, e in zip(done[unit], ended) if not e)
            if here > 0:
                estimates.append(remaining * elapsed / here)
        return min(estimates, default=None)

    def _progress(self) -> None:
        done_runs, total = self._count("finished", "failed"), len(self.state)
        done = self._done()
        if self.at_start is None:
            self.at_start = {unit: sum(v) for unit, v in done.items()}
        elapsed = time.monotonic() - self.started
        evaluations = sum(done["evaluations"])
        rate = (evaluations - self.at_start["evaluations"]) / elapsed if elapsed > 0 else 0.0
        seconds = self._seconds_left(done, elapsed)
        left = "" if seconds is None else f", ~{seconds / 60:.0f} min left at {rate:.1f} evaluations/s"
        width = 20
        bar = "#" * round(width * done_runs / total) + "-" * (width - round(width * done_runs / total))
        self._say(f"study {self.study.name} [{bar}] {done_runs}/{total} runs done, {len(self.procs)} running, "
                  f"{evaluations} evaluations{left}")

    # ---- results ---------------------------------------------------------------------------

    def rows(self) -> list[dict[str, Any]]:
        return [self.state[p.farm]["row"] for p in self.study.runs() if self.state[p.farm]["row"]]

    def write_results(self) -> None:
        from .figures import write_figures

        rows = self.rows()
        experiments = [e.name for e in self.study.experiments]
        behaviours = [b.name for b in self.study.behaviours]
        if rows:
            buf = io.StringIO()
            columns = list(dict.fromkeys(k for r in rows for k in r))  # experiments' fitnesses have their own
            writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
            write_atomic(self.dir / "runs.csv", buf.getvalue())
        write_atomic(self.dir / "summary.md",
                     summary_markdown(self.study.name, rows, experiments, behaviours, len(self.state), self.study.groups,
                                      self.study.compare))
        curves = {e: [curve(self.dir / "runs" / r["farm"], r["tournaments"]) for r in rows if r["experiment"] == e] for e in experiments}
        units = {r.get("unit", "tournaments") for r in rows}  # the curves' x axis: what the steps are
        write_figures(self.dir, rows, curves, experiments, behaviours, units.pop() if len(units) == 1 else "steps")

    def report(self) -> int:
        """Makes every finished run's row again from its run directory and writes the tables
        and figures, running nothing (a study file's new `compare`, or a newer evofarm's columns)."""
        from evofarm.exit_codes import ExitStatus

        if not self.state_path.is_file():
            raise EvofarmError(f"no study in {self.dir} (no study.json): run it first")
        self._hold()
        self._load()
        finished = [f for f, s in self.state.items() if s["state"] == "finished"]
        for n, farm in enumerate(finished, 1):
            plan = self.plans[farm]
            self.state[farm]["row"] = run_row(self.dir / "runs" / farm, plan.experiment.name, plan.seed,
                                              self.study.behaviours)
            self._say(f"row {n}/{len(finished)}: {farm} (best {self.state[farm]['row']['best_fitness']:.4g})")
        self._save()
        self.write_results()
        self._say(f"study {self.study.name}: tables of {len(finished)} of {len(self.state)} runs written in {self.dir}")
        return ExitStatus.SUCCESS

    # ---- the loop ----------------------------------------------------------------------------

    def run(self) -> int:
        from evofarm.exit_codes import ExitStatus

        self._hold()
        self._load()
        waiting = [f for f, s in self.state.items() if s["state"] == "waiting"]
        if not waiting:
            self._say(f"study {self.study.name}: all {len(self.state)} runs ended "
                      f"({self._count('failed')} failed); results in {self.dir}")
            return ExitStatus.SUCCESS if not self._count("failed") else ExitStatus.ERROR
        self._say(f"study {self.study.name}: {len(self.state)} runs ({self._count('finished')} finished, "
                  f"{len(waiting)} to go), {self.concurrent} at once, in {self.dir}")

        def on_signal(signum, frame):
            self.stop_signal = signum

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        last_progress = 0.0
        try:
            endpoints = self._start_helpers()
            while self.stop_signal is None:
                for farm, proc in list(self.procs.items()):
                    if proc.poll() is not None:
                        self._ended(farm, proc.returncode)
                waiting = [f for f in self.plans if self.state[f]["state"] == "waiting"]
                queue = [f for f in waiting if self._ready(f)]
                while queue and len(self.procs) < self.concurrent and self.stop_signal is None:
                    self._start(queue.pop(0), endpoints)
                if not self.procs and not queue:
                    break
                for helper in self.helpers:
                    if helper.poll() is not None:
                        raise EvofarmError(f"a process of the study exited with {helper.returncode}: see {self.dir / 'logs'}")
                if time.monotonic() - last_progress >= PROGRESS_S:
                    self._progress()
                    last_progress = time.monotonic()
                time.sleep(POLL_S)
        finally:
            self._stop_all()
            for farm in list(self.procs):
                self.state[farm]["state"] = "waiting"
            self._save()
            for s, handler in old.items():
                signal.signal(s, handler)
        if self.stop_signal is not None:
            self._say(f"study {self.study.name} interrupted: {self._count('finished')}/{len(self.state)} runs "
                      "finished; start it again to go on")
            return ExitStatus.CTRL_C
        self._progress()
        self._say(f"study {self.study.name} done: runs.csv, summary.md and figures in {self.dir}")
        return ExitStatus.SUCCESS if not self._count("failed") else ExitStatus.ERROR
