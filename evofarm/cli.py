"""Provides the `evofarm` command line: one parser, one table of subcommands, one error wrapper.

Every user mistake (`ConfigError`, a bad flag) becomes one line on stderr and exit status 2;
a run-time failure exit status 1; Ctrl-C 130. ``--traceback`` shows the Python traceback.
"""

from __future__ import annotations

import argparse
import faulthandler
import os
import signal
import sys
from typing import Sequence, TextIO

from .exit_codes import ExitStatus


class UsageError(Exception):
    """A command-line argument is wrong (exit status 2)."""


def cmd_presets(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.common.experiment import field_reference, preset_names
    from evofarm.robots import load

    if args.fields:
        if args.name:
            raise UsageError("evofarm presets: --fields lists every field; it takes no preset")
        out.write(field_reference())
        return ExitStatus.SUCCESS
    if args.name:
        from evofarm.server.runner import check_experiment

        exp = load(args.name)
        check_experiment(exp)  # what `run` would refuse, refused here too
        out.write(exp.to_toml())
        return ExitStatus.SUCCESS
    from evofarm.common.errors import ConfigError

    names = preset_names()
    width = max(map(len, names))
    unloadable = []
    for name in names:
        try:
            exp = load(name)
        except ConfigError as err:  # it names what no installed plug-in gives: said once, below
            unloadable.append((name, err))
            continue
        out.write(f"{name:<{width}}  {exp.summary()}\n")
    if unloadable:
        sys.stderr.write(f"evofarm: {len(unloadable)} preset(s) cannot be loaded here (a plug-in they need is not "
                         "installed?): " + "; ".join(f"{n}: {e}" for n, e in unloadable) + "\n")
    return ExitStatus.SUCCESS


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line and status 2, as for every other user mistake
        raise UsageError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="evofarm", description="Distributed evolution of walking controllers.")
    parser.add_argument("--traceback", action="store_true", help="show Python tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("presets", help="list the shipped experiments (or print one as TOML)")
    p.add_argument("name", nargs="?", help="a preset or TOML file to print fully resolved")
    p.add_argument("--fields", action="store_true", help="print every experiment field with its default and meaning "
                   "(Markdown: docs/experiment-fields.md), plug-ins' included")
    p.set_defaults(func=cmd_presets)

    from . import dashboard_commands, farm_commands, run_commands, study_commands

    farm_commands.add_parsers(sub)
    run_commands.add_parsers(sub)
    dashboard_commands.add_parsers(sub)
    study_commands.add_parsers(sub)
    for name, command in sub.choices.items():
        command.epilog = f"example: {EXAMPLES[name]}"
        if command.description is None:  # the epilog on one line, as typed
            command.formatter_class = argparse.RawDescriptionHelpFormatter
    return parser


# One line a command, shown at the end of its --help.
EXAMPLES = {
    "presets": "evofarm presets darwin-e16-upright > mine.toml",
    "server": "evofarm server darwin-e16 --listen tcp/0.0.0.0:7447",
    "run": "evofarm run darwin-e16-upright --workers 2 --max-tournaments 500 --seed 1",
    "worker": "evofarm worker --connect tcp/192.168.1.10:7447 --procs 4",
    "router": "evofarm router --listen tcp/0.0.0.0:7447",
    "status": "evofarm status --connect tcp/127.0.0.1:7447 --farm darwin-e16",
    "replay": "evofarm replay runs/darwin-e16 --gif best.gif",
    "fit-sines": "evofarm fit-sines walk.csv --experiment nao-sines-ga --period 0.76 --skip 1.52 --out sines.toml",
    "learn-cpg": "evofarm learn-cpg walk.csv --experiment nao-cpg --period 0.76 --skip 1.52 --out cpg.toml",
    "record-keyframes": "evofarm record-keyframes walk.csv --experiment nao-keyframes --out keyframes.toml",
    "export": "evofarm export runs/darwin-e16 --best --out best.json",
    "plot": "evofarm plot runs/darwin-e16 --out plots/",
    "dashboard": "evofarm dashboard --connect tcp/127.0.0.1:7447 --farm darwin-e16",
    "web": "evofarm web --connect tcp/127.0.0.1:7447 --farm darwin-e16 --port 8000",
    "control": "evofarm control pause --connect tcp/127.0.0.1:7447 --farm darwin-e16 --run-dir runs/darwin-e16",
    "study": "evofarm study studies/neural-walkers-500.toml --workers 2",
}




def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    """Runs one command; returns its exit status."""
    from evofarm.common.errors import EvofarmError

    if argv is None:  # a program, not a call from Python: `kill -USR1 PID` prints where every thread is
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    out = out or sys.stdout
    argv = list(sys.argv[1:] if argv is None else argv)
    show_traceback = "--traceback" in argv
    try:
        args = build_parser().parse_args(argv)
        status = int(args.func(args, out))
        out.flush()  # here, not at exit: a reader gone by then is one more case of the pipe below
        return status
    except BrokenPipeError:
        # The reader of a pipe went away (`evofarm presets | head -1`): nothing more to say, and
        # Python's flush at exit must not say it either.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except SystemExit as done:  # --help
        return int(done.code or 0)
    except KeyboardInterrupt:
        sys.stderr.write("evofarm: interrupted\n")
        return ExitStatus.CTRL_C
    except (UsageError, EvofarmError) as err:
        if show_traceback:
            raise
        from evofarm.common.errors import ConfigError

        status = ExitStatus.USAGE if isinstance(err, (UsageError, ConfigError)) else ExitStatus.ERROR
        prefix = "" if isinstance(err, UsageError) else "evofarm: "
        sys.stderr.write(f"{prefix}{err}\n")
        return status
