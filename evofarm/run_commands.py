"""Provides the commands that read a run directory or a recording: `evofarm replay`, `export`,
`plot`, `fit-sines` and `record-keyframes`."""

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
    p.add_argument("--out", type=Path, metavar="FILE", help="write there instead of standard output")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("plot", help="fitness curves, the best's path, traces and gait as PNG")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    p.add_argument("--out", type=Path, metavar="DIR", help="where to write the PNGs (default RUN_DIR/plots)")
    p.set_defaults(func=cmd_plot)


def _individual(run_dir: Path, ind_id: int | None):
    from evofarm.server.run_reader import best_individual, find_individual
    from evofarm.server.runner import read_run

    run = read_run(run_dir)
    record = best_individual(run_dir, run) if ind_id is None else find_individual(run, ind_id)
    return run, record


# ---- replay ----------------------------------------------------------------------------------------


def cmd_replay(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.server.runner import other_versions_note, settings_note
    from evofarm.worker.evaluation import Evaluator
    from evofarm.worker.render import render_gif, replay_gui
    from evofarm.worker.replay import gait_of

    run, record = _individual(args.run_dir, args.id)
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

    from evofarm.cli import load
    from evofarm.common import sines

    exp = load(args.experiment)
    if exp.controller.kind != "sines":
        raise ConfigError("--experiment", args.experiment, "a controller.kind = 'sines' experiment")
    if not args.period > 0:
        raise ConfigError("--period", args.period, "seconds > 0")
    rows = _trace_rows(args.trace, exp)
    t = np.array([float(r["time"]) for r in rows])
    keep = t >= args.skip
    values = []
    for s in exp.controller.outputs:
        q = np.radians([float(r[s]) for r in rows])  # traces hold degrees
        params, r2 = sines.fit(t[keep], q[keep], 2 * math.pi / args.period, exp.sines.terms)
        values += params.ravel().tolist()
        out.write(f"{s:16s} R^2 {r2:.4f}\n")
    from dataclasses import replace

    fitted = replace(exp, sines=replace(exp.sines, start=tuple(values)))
    args.out.write_text(f"# {args.experiment} with the sums of sines fitted to {args.trace.name} "
                        f"(period {args.period:g} s) as its start genome.\n" + fitted.to_toml())
    out.write(f"fit of {len(exp.controller.outputs)} servos written to {args.out}\n")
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


def cmd_record_keyframes(args: argparse.Namespace, out: TextIO) -> int:
    """A trace's servo targets every --every frames from --skip on, as a keyframes experiment:
    where the recorded controller drove a servo, the target it commanded at each frame (a trace's
    row holds the outputs of the frame before: row f + 1's `out_` columns), else the angle
    measured then."""
    from dataclasses import replace

    from evofarm.cli import load
    from evofarm.robots import catalog

    exp = load(args.experiment)
    if exp.controller.kind != "keyframes":
        raise ConfigError("--experiment", args.experiment, "a controller.kind = 'keyframes' experiment")
    if args.every < 1:
        raise ConfigError("--every", args.every, "a whole number of frames >= 1")
    if args.loop is not None and not args.loop > 0:
        raise ConfigError("--loop", args.loop, "seconds > 0")
    rows = _trace_rows(args.trace, exp)
    ranges = catalog()[exp.robot.name].servo_range
    frames = [(r, nxt) for r, nxt in zip(rows, rows[1:]) if float(r["time"]) >= args.skip][:: args.every]
    t0 = float(frames[0][0]["time"]) if frames else 0.0
    if args.loop is not None:
        frames = [f for f in frames if float(f[0]["time"]) - t0 < args.loop]
    if len(frames) < 2:
        raise ConfigError("--skip", args.skip, f"a time that leaves two frames or more of the trace's "
                          f"{float(rows[-1]['time']):g} s")
    commanded = [s for s in exp.controller.outputs if rows[0].get(f"out_{s}", "") != ""]
    angles = []
    for r, nxt in frames:
        for s in exp.controller.outputs:
            if s in commanded:  # o in [-1, 1] over the servo's range
                lo, hi = ranges[s]
                angles.append(lo + (float(nxt[f"out_{s}"]) + 1.0) / 2.0 * (hi - lo))
            else:
                angles.append(math.radians(float(r[s])))  # traces hold measured angles in degrees
    times = tuple(round(float(r["time"]) - t0, 9) for r, _ in frames)
    recorded = replace(exp, keyframes=replace(exp.keyframes, times=times, angles=tuple(angles),
                                              loop_s=args.loop if args.loop is not None else exp.keyframes.loop_s))
    args.out.write_text(f"# {args.experiment} playing {args.trace.name} from {args.skip:g} s, every {args.every} "
                        f"frame(s).\n" + recorded.to_toml())
    servos = len(exp.controller.outputs)
    out.write(f"{len(times)} keyframes of {servos} servos ({len(commanded)} commanded targets, "
              f"{servos - len(commanded)} measured angles) written to {args.out}\n")
    return ExitStatus.SUCCESS


# ---- export ----------------------------------------------------------------------------------------


def cmd_export(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.server.run_reader import population
    from evofarm.server.runner import read_run

    if args.population:
        data = population(read_run(args.run_dir))
    else:
        data = _individual(args.run_dir, args.id)[1]
    text = json.dumps(data, indent=1) + "\n"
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

    rows = RunStore(args.run_dir).progress_rows()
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
    for path in written:
        out.write(f"wrote {path}\n")
    return ExitStatus.SUCCESS


def _save(fig, path: Path, plt) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
