"""Provides the commands that read a run directory or a recording: `evofarm replay`, `export`,
`plot`, `fit-sines`, `learn-cpg` and `record-keyframes`."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, TextIO

from evofarm.common.errors import ConfigError
from evofarm.exit_codes import ExitStatus


def add_parsers(sub) -> None:
    p = sub.add_parser("replay", help="re-simulate an individual of a run")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--id", type=int, help="the individual's id")
    which.add_argument("--best", action="store_true", help="the best individual (the default)")
    which.add_argument("--cell", metavar="I,J", help="the elite in this archive cell (a map-elites run)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--trace", type=Path, metavar="FILE.csv", help="write the per-frame trace as CSV")
    p.add_argument("--gif", type=Path, metavar="FILE", help="render the walk headless as an animated GIF")
    p.add_argument("--gui", action="store_true", help="watch it in the PyBullet window (needs a display)")
    p.add_argument("--footprints", type=Path, metavar="DIR",
                   help="a metronome experiment's footprint graphs (PNG) on the training and test schedules "
                        "(with --gif: beside the GIF too)")
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("fit-sines", help="fit sums of sines to a recorded motion (a replay's --trace CSV)")
    p.add_argument("trace", type=Path, metavar="TRACE.csv")
    p.add_argument("--experiment", required=True, help="a controller.kind = 'sines' experiment: its servos and terms")
    p.add_argument("--period", type=float, required=True, metavar="S", help="the motion's period (s): the base frequency")
    p.add_argument("--skip", type=float, default=0.0, metavar="S", help="leave out the first S seconds (a gait's start)")
    p.add_argument("--out", type=Path, required=True, metavar="EXP.toml",
                   help="the experiment written: the given one with the fit as [sines] start")
    p.set_defaults(func=cmd_fit_sines)

    p = sub.add_parser("learn-cpg", help="teach the adaptive CPG a recorded motion (a replay's --trace CSV)")
    p.add_argument("trace", type=Path, metavar="TRACE.csv")
    p.add_argument("--experiment", required=True, help="a controller.kind = 'adaptive-cpg' experiment: its servos")
    p.add_argument("--period", type=float, required=True, metavar="S", help="the motion's period (s)")
    p.add_argument("--skip", type=float, default=0.0, metavar="S",
                   help="the period learnt starts S seconds into the trace (past a gait's start)")
    p.add_argument("--seconds", type=float, default=200.0, metavar="S", help="how long the teaching runs (s)")
    p.add_argument("--out", type=Path, required=True, metavar="EXP.toml", help="the experiment written, with what was learnt")
    p.set_defaults(func=cmd_learn_cpg)

    p = sub.add_parser("record-keyframes", help="a recorded motion (a replay's --trace CSV) as a keyframes experiment")
    p.add_argument("trace", type=Path, metavar="TRACE.csv")
    p.add_argument("--experiment", required=True, help="a controller.kind = 'keyframes' experiment: its robot and servos")
    p.add_argument("--skip", type=float, default=0.0, metavar="S", help="start the motion S seconds into the trace")
    p.add_argument("--every", type=int, default=1, metavar="K", help="a keyframe every K frames of the trace")
    p.add_argument("--loop", type=float, metavar="S", help="keep S seconds and repeat them (a gait's period)")
    p.add_argument("--out", type=Path, required=True, metavar="EXP.toml", help="the experiment written, with the motion")
    p.set_defaults(func=cmd_record_keyframes)

    p = sub.add_parser("export", help="write individuals of a run as JSON")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--best", action="store_true", help="the best individual (the default)")
    which.add_argument("--id", type=int, help="one individual by id")
    which.add_argument("--population", action="store_true", help="the whole grid")
    which.add_argument("--archive", action="store_true", help="a map-elites run's archive, as CSV")
    p.add_argument("--out", type=Path, metavar="FILE", help="write there instead of standard output")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("plot", help="fitness curves, the best's path, traces and gait as PNG")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    p.add_argument("--out", type=Path, metavar="DIR", help="where to write the PNGs (default RUN_DIR/plots)")
    p.set_defaults(func=cmd_plot)


def _individual(run_dir: Path, ind_id: int | None, cell: str | None = None):
    from evofarm.server.run_reader import best_individual, elite_at, find_individual
    from evofarm.server.runner import read_run

    run = read_run(run_dir)
    if cell is not None:
        return run, elite_at(run, cell)
    record = best_individual(run_dir, run) if ind_id is None else find_individual(run, ind_id)
    return run, record


# ---- replay ----------------------------------------------------------------------------------------


def cmd_replay(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.server.runner import other_versions_note, settings_note
    from evofarm.worker.evaluation import Evaluator
    from evofarm.worker.render import render_gif, replay_gui
    from evofarm.worker.replay import gait_of

    run, record = _individual(args.run_dir, args.id, args.cell)
    exp = run.experiment
    values = exp.template().from_wire(record["genome"]).values
    if args.gui:
        result = replay_gui(lambda gui: Evaluator(exp, gui=gui), values)
    elif args.gif:
        ev = Evaluator(exp)
        result = render_gif(ev, values, args.gif)
        ev.close()
    else:
        ev = Evaluator(exp)
        result = ev.evaluate(values, trace=True)
        ev.close()
    if args.trace:
        result.traces[0].write_csv(str(args.trace))
    footprints = []
    if (args.footprints or args.gif) and exp.controller.kind == "metronome-rnn":
        from evofarm.worker.footprints import write_footprints

        where = args.footprints or args.gif.parent
        footprints = write_footprints(exp, values, where, f"{args.gif.stem}-footprints" if args.gif and not args.footprints
                                      else "footprints")
    gait = gait_of(exp, result)
    summary: dict[str, Any] = {"id": record["id"], **result.to_dict(), "stored_fitness": record.get("fitness"),
                               "distance_m": round(gait.distance_m, 4), "oscillating": gait.oscillating,
                               "locomotion": gait.locomotion, "period_s": gait.period_s}
    notes = [n for n in (other_versions_note(run.journal_records), settings_note(exp)) if n]
    if args.json:
        summary["notes"] = notes
        out.write(json.dumps(summary) + "\n")
    else:
        out.write(f"individual {record['id']}: fitness {result.fitness:.6g} (stored {record.get('fitness')})\n"
                  f"  {result.components[0].text()}\n"
                  f"  ended by: {result.reason}; {gait.distance_m:.3f} m from the start after {gait.duration_s:.2f} s; "
                  f"{'oscillating' if gait.oscillating else 'not oscillating'}"
                  f"{f' (period {gait.period_s:.2f} s)' if gait.period_s else ''}\n")
        stored = record.get("fitness")
        if stored is not None and stored != result.fitness:
            out.write("  the stored fitness differs: this individual was evaluated by another version of\n"
                      "  evofarm's simulation or controller (replays are bit-identical with the same code)\n")
        for note in notes:
            out.write(f"  {note}\n")
        for path, what in ((args.trace, "trace"), (args.gif, "GIF"), *((f, "footprint graph") for f in footprints)):
            if path:
                out.write(f"  {what} written to {path}\n")
    return ExitStatus.SUCCESS


# ---- recordings ------------------------------------------------------------------------------------


def cmd_fit_sines(args: argparse.Namespace, out: TextIO) -> int:
    import numpy as np

    from evofarm.robots import load
    from evofarm.common import sines

    exp = load(args.experiment)
    if exp.controller.kind != "sines":
        raise ConfigError("--experiment", args.experiment, "a controller.kind = 'sines' experiment")
    if not args.period > 0:
        raise ConfigError("--period", args.period, "seconds > 0")
    times, motion, _ = _motion(_trace_rows(args.trace, exp), exp, args.skip)
    if len(times) < 2:
        raise ConfigError("--skip", args.skip, "a time that leaves two frames or more of the trace")
    values = []
    for s in exp.controller.outputs:
        params, r2 = sines.fit(np.array(times), np.array(motion[s]), 2 * math.pi / args.period, exp.sines.terms)
        values += params.ravel().tolist()
        out.write(f"{s:16s} R^2 {r2:.4f}\n")
    from dataclasses import replace

    fitted = replace(exp, sines=replace(exp.sines, start=tuple(values)))
    args.out.write_text(f"# {args.experiment} with the sums of sines fitted to {args.trace.name} "
                        f"(period {args.period:g} s) as its start genome.\n" + fitted.to_toml())
    out.write(f"fit of {len(exp.controller.outputs)} servos written to {args.out}\n")
    return ExitStatus.SUCCESS


START = 0.98  # the oscillators' first frequencies, times the harmonics of the period


def cmd_learn_cpg(args: argparse.Namespace, out: TextIO) -> int:
    """One period of a trace's motion (`_motion`), each servo's deviation from its mean taught to
    a pool of adaptive oscillators (`adaptive_cpg.learn`), scaled to a peak of 1 while it learns
    (the oscillators' amplitude is sqrt(mu) = 1) and sampled every millisecond (periodic linear
    interpolation of the trace's frames); the oscillators start at START times 1, 2, 3, ... times the
    period's frequency."""
    import numpy as np

    from evofarm.robots import load
    from evofarm.common import adaptive_cpg, cpg_controller

    exp = load(args.experiment)
    if exp.controller.kind != cpg_controller.KIND:
        raise ConfigError("--experiment", args.experiment, f"a controller.kind = '{cpg_controller.KIND}' experiment")
    if not args.period > 0:
        raise ConfigError("--period", args.period, "seconds > 0")
    if not args.seconds >= args.period:
        raise ConfigError("--seconds", args.seconds, f"at least the period, {args.period:g} s")
    times, motion, _ = _motion(_trace_rows(args.trace, exp), exp, args.skip)
    keep = [i for i, t in enumerate(times) if t - times[0] < args.period - 1e-9] if times else []
    if len(keep) < 4 or times[-1] - times[0] < args.period - exp.simulation.frame_s - 1e-9:
        raise ConfigError("--skip", args.skip, f"a time that leaves a whole period ({args.period:g} s) of the trace")
    outputs, dt, k = exp.controller.outputs, 1e-3, exp.adaptive_cpg.oscillators
    t = np.array([times[i] - times[0] for i in keep])
    fine = np.arange(0.0, args.period, dt)
    q = np.column_stack([np.interp(fine, t, [motion[s][i] for i in keep], period=args.period) for s in outputs])
    offset = q.mean(axis=0)
    scale = np.abs(q - offset).max(axis=0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    base = 2 * math.pi / args.period
    omega0 = np.tile(START * base * np.arange(1, k + 1), (len(outputs), 1))
    chain = cpg_controller.parents(outputs)
    out.write(f"teaching {len(outputs)} servos x {k} oscillators for {args.seconds:g} s ...\n")
    learnt = adaptive_cpg.learn((q - offset) / scale, dt, omega0, chain, args.seconds)
    alpha = learnt["alpha"] * scale[:, None]
    # The phases at the trace's time 0, as playback starts: the motion's time, not the period's.
    phase = np.mod(learnt["phase"] - learnt["omega"] * times[0] + math.pi, 2 * math.pi) - math.pi
    played = np.array([adaptive_cpg.playback(learnt["omega"], alpha, phase, times[0] + x) for x in fine]) + offset
    for j, s in enumerate(outputs):
        total = float(np.sum((q[:, j] - offset[j]) ** 2))
        r2 = 1.0 - float(np.sum((q[:, j] - played[:, j]) ** 2)) / total if total > 0 else 1.0
        parts = ", ".join(f"{w / base:.3f}f:{a:+.3f}" for w, a in zip(learnt["omega"][j], alpha[j]))
        out.write(f"{s:16s} R^2 {r2:.4f}  (frequency/the period's: amplitude rad) {parts}\n")
    from dataclasses import replace

    taught = replace(exp, adaptive_cpg=replace(exp.adaptive_cpg, omega=tuple(learnt["omega"].ravel().tolist()),
                                               alpha=tuple(alpha.ravel().tolist()),
                                               phase=tuple(phase.ravel().tolist()),
                                               offset=tuple(offset.tolist())))
    args.out.write_text(f"# {args.experiment} with the adaptive CPG taught {args.trace.name} (period {args.period:g} s, "
                        f"from {args.skip:g} s, {args.seconds:g} s of teaching).\n" + taught.to_toml())
    out.write(f"learnt CPG of {len(outputs)} servos written to {args.out}\n")
    return ExitStatus.SUCCESS


def _trace_rows(path: Path, exp) -> list[dict[str, str]]:
    """A replay's --trace CSV, with a time and every servo ``exp`` drives.

    Raises:
        ConfigError: not readable, empty, or a column missing.
    """
    import csv

    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as err:
        raise ConfigError("TRACE", str(path), f"a readable trace CSV ({err.strerror})") from None
    if not rows:
        raise ConfigError("TRACE", str(path), "a trace CSV with rows (replay --trace)")
    missing = [s for s in exp.controller.outputs if s not in rows[0]]
    if missing or "time" not in rows[0]:
        raise ConfigError("TRACE", str(path), "a trace with time and every servo of the experiment; missing: "
                          + ", ".join(missing or ["time"]))
    return rows


def _motion(rows: list[dict[str, str]], exp, skip: float) -> tuple[list[float], dict[str, list[float]], int]:
    """The motion a trace recorded from ``skip`` s on: its times and each servo's angles (rad),
    where the recorded controller drove the servo the target it commanded at each frame (a
    trace's row holds the outputs of the frame before: row f + 1's `out_` columns), else the
    angle measured then; and how many servos were commanded."""
    from evofarm.robots import catalog

    ranges = catalog()[exp.robot.name].servo_range
    frames = [(r, nxt) for r, nxt in zip(rows, rows[1:]) if float(r["time"]) >= skip]
    commanded = {s for s in exp.controller.outputs if rows[0].get(f"out_{s}", "") != ""}
    motion: dict[str, list[float]] = {}
    for s in exp.controller.outputs:
        if s in commanded:  # o in [-1, 1] over the servo's range
            lo, hi = ranges[s]
            motion[s] = [lo + (float(nxt[f"out_{s}"]) + 1.0) / 2.0 * (hi - lo) for _, nxt in frames]
        else:
            motion[s] = [math.radians(float(r[s])) for r, _ in frames]  # traces hold degrees
    return [float(r["time"]) for r, _ in frames], motion, len(commanded)


def cmd_record_keyframes(args: argparse.Namespace, out: TextIO) -> int:
    """A trace's motion (`_motion`) every --every frames from --skip on, as a keyframes experiment."""
    from dataclasses import replace

    from evofarm.robots import load

    exp = load(args.experiment)
    if exp.controller.kind != "keyframes":
        raise ConfigError("--experiment", args.experiment, "a controller.kind = 'keyframes' experiment")
    if args.every < 1:
        raise ConfigError("--every", args.every, "a whole number of frames >= 1")
    if args.loop is not None and not args.loop > 0:
        raise ConfigError("--loop", args.loop, "seconds > 0")
    rows = _trace_rows(args.trace, exp)
    times, motion, commanded = _motion(rows, exp, args.skip)
    keep = list(range(0, len(times), args.every))
    t0 = times[0] if times else 0.0
    if args.loop is not None:
        keep = [i for i in keep if times[i] - t0 < args.loop - 1e-6]  # a trace's times carry float noise
    if len(keep) < 2:
        raise ConfigError("--skip", args.skip, f"a time that leaves two frames or more of the trace's "
                          f"{float(rows[-1]['time']):g} s")
    angles = [motion[s][i] for i in keep for s in exp.controller.outputs]
    times = tuple(round(times[i] - t0, 9) for i in keep)
    recorded = replace(exp, keyframes=replace(exp.keyframes, times=times, angles=tuple(angles),
                                              loop_s=args.loop if args.loop is not None else exp.keyframes.loop_s))
    args.out.write_text(f"# {args.experiment} playing {args.trace.name} from {args.skip:g} s, every {args.every} "
                        f"frame(s).\n" + recorded.to_toml())
    servos = len(exp.controller.outputs)
    out.write(f"{len(times)} keyframes of {servos} servos ({commanded} commanded targets, "
              f"{servos - commanded} measured angles) written to {args.out}\n")
    return ExitStatus.SUCCESS


# ---- export ----------------------------------------------------------------------------------------


def _csv(columns: list[str], rows: list[list[Any]]) -> str:
    import csv
    import io

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows([repr(v) if isinstance(v, float) else v for v in row] for row in rows)
    return buf.getvalue()


def cmd_export(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.server.run_reader import archive_rows, population
    from evofarm.server.runner import read_run

    if args.archive:
        text = _csv(*archive_rows(read_run(args.run_dir)))
    elif args.population:
        text = json.dumps(population(read_run(args.run_dir)), indent=1) + "\n"
    else:
        text = json.dumps(_individual(args.run_dir, args.id)[1], indent=1) + "\n"
    if args.out:
        args.out.write_text(text)
        out.write(f"wrote {args.out}\n")
    else:
        out.write(text)
    return ExitStatus.SUCCESS


# ---- plot ------------------------------------------------------------------------------------------


def cmd_plot(args: argparse.Namespace, out: TextIO) -> int:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ConfigError("plot", "matplotlib", "installed: pip install 'evofarm[images]'") from None
    from evofarm.worker.evaluation import Evaluator

    run, record = _individual(args.run_dir, None)
    exp = run.experiment
    outdir = args.out or args.run_dir / "plots"
    outdir.mkdir(parents=True, exist_ok=True)
    from evofarm.server.run_store import RunStore

    rows = RunStore(args.run_dir).stats.rows()
    written = []

    fig, ax = plt.subplots(figsize=(7, 4))
    if rows:
        t = [r.steps for r in rows]
        ax.plot(t, [r.max_fitness for r in rows], label="max fitness")
        ax.plot(t, [r.mean_fitness for r in rows], label="mean fitness")
    unit = run.strategy.unit
    ax.set_xlabel(unit)
    ax.set_ylabel("fitness")
    every = f" (one point every {rows[1].steps - rows[0].steps} {unit})" if len(rows) > 1 else ""
    ax.set_title(f"{args.run_dir.name}: fitness{every}")
    ax.legend()
    ax.grid(alpha=0.3)
    written.append(_save(fig, outdir / "fitness.png", plt))

    rates = RunStore(args.run_dir).stats.throughput()
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot([t / 60 for t, _ in rates], [r for _, r in rates], color="tab:orange")
    ax.set_xlabel("run time (min)")
    ax.set_ylabel("evaluations/s")
    ax.set_title(f"{args.run_dir.name}: evaluations per second, between progress rows")
    ax.grid(alpha=0.3)
    written.append(_save(fig, outdir / "throughput.png", plt))

    ev = Evaluator(exp)
    result = ev.evaluate(exp.template().from_wire(record["genome"]).values, trace=True)
    ev.close()
    tr = result.traces[0]

    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(tr.column("x"), tr.column("y"), color="tab:red")
    ax.plot([0], [0], "o", color="tab:blue", label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"path of individual {record['id']} ({result.reason})")
    ax.legend()
    ax.grid(alpha=0.3)
    written.append(_save(fig, outdir / "best_path.png", plt))

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    time_s = tr.column("time")
    for name in (n for n in exp.controller.outputs if n != "cpg"):
        axes[0].plot(time_s, tr.column(name), label=name, lw=0.9)
    axes[0].set_ylabel("servo angle (deg)")
    axes[0].legend(ncol=5, fontsize=7)
    for a in "xyz":
        axes[1].plot(time_s, tr.column(f"accel_{a}"), label=f"accel {a}", lw=0.9)
        axes[2].plot(time_s, tr.column(f"gyro_{a}"), label=f"gyro {a}", lw=0.9)
    axes[1].set_ylabel("m/s²")
    axes[2].set_ylabel("rad/s")
    axes[2].set_xlabel("time (s)")
    for a in axes[1:]:
        a.legend(fontsize=7)
    axes[0].set_title(f"individual {record['id']}: servos, accelerometer, gyroscope")
    written.append(_save(fig, outdir / "best_traces.png", plt))

    # The gait's phases: each driven servo over the evaluation's last three seconds, one row each.
    names = [n for n in exp.controller.outputs if n != "cpg"]
    last = time_s >= time_s[-1] - 3.0
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 0.9 * len(names) + 1.2), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        ax.plot(time_s[last], tr.column(name)[last], lw=1.0)
        ax.set_ylabel(name, rotation=0, ha="right", va="center", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title(f"individual {record['id']}: servo angles (deg), the last 3 s")
    written.append(_save(fig, outdir / "best_gait.png", plt))
    if getattr(run.strategy, "elites", None) is not None:
        written += _plot_archive(run, args.run_dir.name, outdir, plt)
    for path in written:
        out.write(f"wrote {path}\n")
    return ExitStatus.SUCCESS


def _plot_archive(run, name: str, outdir: Path, plt) -> list[Path]:
    """A map-elites run's archive as a heatmap over its first two dimensions (empty cells blank),
    and its coverage and QD-score against evaluations."""
    import numpy as np

    from evofarm.server.run_reader import archive_curve

    archive = run.strategy
    grid = np.array([[np.nan if v is None else v for v in row] for row in archive.archive_grid()], dtype=float)
    dims = archive.dims
    fig, ax = plt.subplots(figsize=(6, 5))
    extent = [dims[1].lo, dims[1].hi, dims[0].lo, dims[0].hi] if len(dims) > 1 else [0, 1, dims[0].lo, dims[0].hi]
    image = ax.imshow(grid, origin="lower", aspect="auto", extent=extent, cmap="viridis")
    fig.colorbar(image, ax=ax, label="best fitness in the cell")
    ax.set_ylabel(dims[0].name)
    ax.set_xlabel(dims[1].name if len(dims) > 1 else "")
    more = f", best over {', '.join(d.name for d in dims[2:])}" if len(dims) > 2 else ""
    ax.set_title(f"{name}: {len(archive.elites)} elites of {archive.cells_total} cells{more}")
    paths = [_save(fig, outdir / "archive.png", plt)]
    curve = archive_curve(run)
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    axes[0].plot([c[0] for c in curve], [100 * c[1] for c in curve])
    axes[0].set_ylabel("coverage (%)")
    axes[1].plot([c[0] for c in curve], [c[2] for c in curve])
    axes[1].set_ylabel("QD-score")
    axes[1].set_xlabel("evaluations")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{name}: the archive's coverage and QD-score")
    paths.append(_save(fig, outdir / "archive_curves.png", plt))
    return paths


def _save(fig, path: Path, plt) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
