"""The `study` command: many runs of several experiments on one fleet (see evofarm.study)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TextIO


def add_parsers(sub) -> None:
    p = sub.add_parser("study", help="many runs of several experiments, with the statistics over them")
    p.add_argument("study", help="a study file (TOML; see studies/)")
    p.add_argument("--dir", type=Path, help="the study's directory (default runs/<study name>)")
    p.add_argument("--workers", type=int, default=0, metavar="N",
                   help="local worker processes serving the study's farms (default 0: fleets join with "
                        "`evofarm worker --connect`)")
    p.add_argument("--concurrent", type=int, metavar="K",
                   help="runs at once (default: the file's, or enough to keep the workers busy)")
    p.add_argument("--listen", action="append", metavar="EP", help="the study's router listens here (default tcp/0.0.0.0:7447)")
    p.add_argument("--connect", action="append", metavar="EP", help="use the router here instead of starting one")
    p.add_argument("--report", action="store_true",
                   help="make the finished runs' rows, the tables and the figures again from the run "
                        "directories, running nothing")
    p.set_defaults(func=cmd_study)


def cmd_study(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.common.errors import ConfigError
    from evofarm.study.spec import load_study
    from evofarm.study.supervisor import StudyRun

    if args.workers < 0:
        raise ConfigError("--workers", args.workers, "a whole number >= 0")
    if args.concurrent is not None and args.concurrent < 1:
        raise ConfigError("--concurrent", args.concurrent, "a whole number >= 1")
    study = load_study(args.study)
    directory = args.dir or Path("runs") / study.name
    supervisor = StudyRun(study, directory, out, args.workers, args.concurrent, args.listen, args.connect)
    return supervisor.report() if args.report else supervisor.run()
