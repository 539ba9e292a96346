"""Experiments: presets, inheritance, validation and the command line's answers."""

import json
import os
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from evofarm.common.errors import ConfigError
from evofarm.common.experiment import load_experiment, preset_names
from evofarm.robots import catalog

from .farm_helpers import free_port

DATA = Path(__file__).parent / "data"

TABLE_4_1 = {  # E: (I, H, O, arms, cpg, h_min, cod, sloped, fitness)
    1: (16, 5, 10, "bent", False, 0.17, 0.0, False, "F1"),
    2: (16, 0, 10, "bent", False, 0.17, 0.0, False, "F2"),
    3: (16, 5, 10, "bent", False, 0.0, 0.0, True, "F2"),
    4: (16, 0, 10, "bent", False, 0.0, 0.0, True, "F2"),
    5: (7, 5, 8, "bent", True, 0.17, 0.0, False, "F2"),
    6: (14, 5, 8, "bent", False, 0.17, 0.0, False, "F2"),
    7: (16, 5, 10, "straight", False, 0.17, 0.05, False, "F3"),
    8: (14, 5, 8, "straight", False, 0.17, 0.05, False, "F3"),
    9: (14, 9, 8, "straight", False, 0.17, 0.05, False, "F3"),
    10: (7, 5, 8, "straight", True, 0.17, 0.05, False, "F3"),
    11: (7, 0, 10, "straight", True, 0.27, 0.05, False, "F4"),
    12: (16, 0, 10, "straight", False, 0.27, 0.05, False, "F4"),
    13: (16, 2, 10, "straight", False, 0.27, 0.05, False, "F4"),
    14: (16, 3, 10, "straight", False, 0.27, 0.05, False, "F4"),
    15: (16, 4, 10, "straight", False, 0.27, 0.05, False, "F4"),
    16: (16, 5, 10, "straight", False, 0.27, 0.05, False, "F4"),
    17: (16, 10, 10, "straight", False, 0.27, 0.05, False, "F4"),
}


RHYTHM = ["rhythm-radial-1dof", "rhythm-radial-1dof-random", "rhythm-radial-2dof", "rhythm-bilateral-2dof", "rhythm-1dof-no-move", "rhythm-1dof-pareto"]
SPDOG = ["spdog-trot", "spdog-trot-es", "spdog-trot-es-small", "spdog-trot-es-slippery", "spdog-me"]
NAO = ["nao-walk", "nao-keyframes", "nao-sines-ga", "nao-cpg", "nao-cpg-curve"]


def test_the_presets_are_listed_in_table_4_1_order_with_the_other_seeds_systems():
    names = preset_names()
    assert {f"darwin-e{i}" for i in range(1, 18)} | {"darwin-e16-upright", "darwin-walk", *RHYTHM, *SPDOG, *NAO} <= set(names)
    assert names[0] == "darwin-e1" and names.index("darwin-e16-f5") == names.index("darwin-e16") + 1
    assert names.index("darwin-e9") < names.index("darwin-e10"), "by the experiment's number, not as text"


@pytest.mark.parametrize("e", sorted(TABLE_4_1))
def test_presets_reproduce_table_4_1(robots, e):
    i, h, o, arms, cpg, h_min, cod, sloped, fit = TABLE_4_1[e]
    exp = load_experiment(f"darwin-e{e}", robots)
    c = exp.controller
    assert (len(c.inputs), c.hidden, len(c.outputs)) == (i, h, o)
    assert exp.robot.arms == arms
    assert ("cpg" in c.inputs) == cpg
    assert exp.fitness.h_min == h_min and exp.fitness.cod_speed == cod and exp.fitness.version == fit
    assert (exp.fitness.slopes_deg == (-0.5, 0.0, 0.5)) == sloped
    assert (exp.evolution.rows, exp.evolution.cols) == (7, 8)


def test_e16_f5_differs_from_e16_only_in_the_fitness_version(robots):
    a, b = load_experiment("darwin-e16", robots), load_experiment("darwin-e16-f5", robots)
    assert b.fitness.version == "F5"
    da, db = a.to_dict(), b.to_dict()
    da["fitness"].pop("version"), db["fitness"].pop("version"), da.pop("description"), db.pop("description")
    assert da["fitness"].pop("delta") == "formula"  # F4's own setting: F5 samples its distance itself
    assert da == db


def test_e16_far_is_the_screened_setting_its_studies_ran(robots):
    """darwin-e16-far names the screen file the far, speed and friction studies ran."""
    screen = Path(__file__).parents[1] / "studies" / "screen" / "up-cpg04-cc-span40-w1-far.toml"
    a, b = load_experiment("darwin-e16-far", robots).to_dict(), load_experiment(str(screen), robots).to_dict()
    a.pop("description"), b.pop("description")
    assert a == b and a["fitness"]["version"] == "upright-far" and a["controller"]["output_span_deg"] == 40.0


def test_table_4_2_inputs_and_outputs(robots):
    e16 = load_experiment("darwin-e16", robots).controller
    assert e16.inputs[:2] == ("ShoulderR", "ShoulderL") and e16.inputs[-6:] == (
        "accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z")
    assert set(e16.outputs) == set(e16.inputs[:10])
    e8 = load_experiment("darwin-e8", robots).controller
    assert not any(n.startswith("Shoulder") for n in e8.inputs + e8.outputs)


def write(tmp_path, text, name="exp.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return str(p)


def test_file_inherits_a_preset_and_overrides_key_by_key(tmp_path, robots):
    path = write(tmp_path, """
        preset = "darwin-e16"
        [controller]
        hidden = 9
        [evolution]
        rows = 4
        """)
    exp = load_experiment(path, robots)
    assert exp.controller.hidden == 9 and len(exp.controller.inputs) == 16
    assert (exp.evolution.rows, exp.evolution.cols) == (4, 8)
    assert exp.fitness.version == "F4"


def test_changing_the_version_changes_its_defaults(tmp_path, robots):
    exp = load_experiment(write(tmp_path, 'preset = "darwin-e16"\n[fitness]\nversion = "F2"\n'), robots)
    assert exp.fitness.h_min == 0.17 and exp.fitness.cod_speed == 0.0


def test_to_toml_loads_back_to_the_same_experiment(tmp_path, robots):
    for name in preset_names():
        exp = load_experiment(name, robots)
        again = load_experiment(write(tmp_path, exp.to_toml()), robots)
        assert again == exp and again.hash == exp.hash


def test_hash_and_layout_identity(robots):
    e16, e17 = load_experiment("darwin-e16", robots), load_experiment("darwin-e17", robots)
    f5 = load_experiment("darwin-e16-f5", robots)
    assert e16.hash != f5.hash and e16.layout == f5.layout != e17.layout
    assert len(e16.template()) == e16.shape.n_loci == 385


def test_the_ctrnn_settings_at_their_defaults_keep_the_layout_of_runs_made_before_them(robots, tmp_path):
    # The layout id of E16 as runs wrote it before tau_unit, output_bias and output_span_deg existed.
    old = json.loads((DATA / "run-v5" / "best.json").read_text())["genome"]["layout"]
    e16 = load_experiment("darwin-e16", robots)
    assert e16.layout == old
    for body in ('tau_unit = "s"', 'output_bias = "centre-crossing"', "output_span_deg = 20.0"):
        other = load_experiment(write(tmp_path, f'preset = "darwin-e16"\n[controller]\n{body}\n'), robots)
        assert other.layout != old and other.hash != e16.hash, body


def test_the_ctrnn_settings_are_refused_on_another_controller(robots, tmp_path):
    with pytest.raises(ConfigError) as err:
        load_experiment(write(tmp_path, 'preset = "darwin-walk"\n[controller]\noutput_span_deg = 20.0\n'), robots)
    assert err.value.field == "controller.output_span_deg" and "ctrnn" in str(err.value)


@pytest.mark.parametrize(
    "body, field, words",
    [
        ('[evolution]\nrowz = 7\n', "evolution.rowz", "a known key"),
        ('[evolution]\nrows = 0\n', "evolution.rows", "an integer from 1"),
        ('[evolution]\nrows = "7"\n', "evolution.rows", "an integer"),
        ('[fitness]\nversion = "F9"\n', "fitness.version", "one of 'F1'"),
        ('[robot]\nname = "hexapod"\n', "robot.name", "'darwin-op'"),
        ('[robot]\narms = "up"\n', "robot.arms", "'straight'"),
        ('[controller]\ninputs = ["Elbow"]\n', "controller.inputs", "darwin-op name"),
        ('[controller]\noutputs = ["cpg"]\n', "controller.outputs", "only with a 'cpg' input"),
        ('[controller]\ntau = [5, 1]\n', "controller.tau", "min < max"),
        ('[controller]\nweight = [-1e308, 1e308]\n', "controller.weight", "finite span"),
        ('[controller]\ntau = [0, 10]\n', "controller.tau", "above 0"),
        ('[simulation]\nframes = 0\n', "simulation.frames", "an integer from 1"),
        ('[fitness]\nslopes_deg = []\n', "fitness.slopes_deg", "non-empty"),
        ('[stop]\nwall_time_s = -1\n', "stop.wall_time_s", "> 0"),
        ('colour = "red"\n', "colour", "a known key"),
        ('evolution = 3\n', "evolution", "table"),
        ('preset = "darwin-e99"\n', "preset", "darwin-e16"),
        ('[evolution\nrows = 7\n', "toml", "valid TOML"),
        ('[fitness]\ndelta = "sampled"\n', "fitness.delta", "'as-run'"),
        ('[fitness]\nversion = "F5"\ndelta = "as-run"\n', "fitness.delta", "a setting of fitness F1, F2, F3, F4, not of F5"),
        ('[controller]\ntau_unit = "ms"\n', "controller.tau_unit", "'s'"),
        ('[controller]\ntau_unit = "s"\ntau = [0.01, 1]\n', "controller.tau", "at least one frame"),
        ('[controller]\noutput_bias = "centre"\n', "controller.output_bias", "'centre-crossing'"),
        ('[controller]\noutput_span_deg = -5\n', "controller.output_span_deg", ">= 0"),
    ],
)
def test_bad_files_are_refused_naming_the_field(tmp_path, robots, body, field, words):
    with pytest.raises(ConfigError) as err:
        load_experiment(write(tmp_path, body), robots)
    assert err.value.field == field
    assert words in str(err.value)


def test_missing_file_and_unknown_preset(robots):
    with pytest.raises(ConfigError, match="existing TOML file"):
        load_experiment("/no/such/file.toml", robots)
    with pytest.raises(ConfigError, match="a preset name"):
        load_experiment("darwin-e0", robots)


def test_preset_must_be_a_name(tmp_path, robots):
    with pytest.raises(ConfigError, match="preset name") as err:
        load_experiment(write(tmp_path, "preset = 5\n"), robots)
    assert err.value.field == "preset"


def _cli(*args):
    exe = Path(sys.executable).with_name("evofarm")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=60, env=dict(os.environ))


def test_cli_lists_presets_with_table_columns():
    done = _cli("presets")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == len(preset_names())
    e16 = next(line for line in lines if line.startswith("darwin-e16 "))
    for part in ("16/5/10", "straight", "CPG no", "27cm", "0.05m/s", "flat", "F4"):
        assert part in e16


@pytest.mark.parametrize(
    "body, needle",
    [
        ("[evolution]\nrowz = 7\n", "evolution.rowz"),
        ("[evolution\n", "valid TOML"),
        ('[robot]\nname = "hexapod"\n', "robot.name"),
        ("[evolution]\nmutation_rate = 1.5\n", "evolution.mutation_rate"),
    ],
)
def test_cli_turns_a_bad_file_into_one_line_and_status_2(tmp_path, body, needle):
    done = _cli("presets", write(tmp_path, body))
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and needle in done.stderr
    assert "Traceback" not in done.stderr


def test_cli_bad_argument_is_status_2():
    done = _cli("presets", "--bogus")
    assert done.returncode == 2 and "Traceback" not in done.stderr


def test_a_run_from_a_directory_that_holds_no_run_is_refused_in_one_line(tmp_path):
    done = _cli("run", "darwin-e16", "--from", str(tmp_path), "--run-dir", str(tmp_path / "r"))
    assert done.returncode == 2 and "--from" in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


# ---- the walking engine's experiments --------------------------------------------------------


def test_darwin_walk_is_the_engine_with_every_gait_parameter_fixed(robots):
    from evofarm.common import walking_engine as we

    exp = load_experiment("darwin-walk", robots)
    assert exp.controller.kind == "walking-engine" and exp.controller.outputs == we.JOINTS and exp.robot.arms == "bent"
    t = exp.template()
    assert len(t) == len(we.EVOLVABLE) and not t.mutable.any()
    defaults = we.GaitParameters()
    assert t.random(np.random.default_rng(0)).values.tolist() == [
        getattr(defaults, n) for n in we.EVOLVABLE]
    assert "[gait]" in exp.to_toml() and load_experiment("darwin-e16", robots).to_toml().count("[gait]") == 0


def test_darwin_walk_evolved_evolves_the_named_parameters_within_their_ranges(robots):
    from evofarm.common import walking_engine as we

    exp = load_experiment("darwin-walk-evolved", robots)
    t = exp.template()
    evolved = [n for n, m in zip(we.EVOLVABLE, t.mutable) if m]
    assert evolved == [n for n in we.EVOLVABLE if n in exp.gait.evolve] and len(evolved) == 11
    for n, lo, hi, m in zip(we.EVOLVABLE, t.lo, t.hi, t.mutable):
        assert (lo, hi) == (we.PARAMETERS[n][1] if m else (getattr(exp.gait, n),) * 2)
    assert exp.layout != load_experiment("darwin-walk", robots).layout


def test_an_experiment_round_trips_through_its_toml(robots, tmp_path):
    for name in ("darwin-walk-evolved", "darwin-e16"):
        exp = load_experiment(name, robots)
        path = tmp_path / f"{name}.toml"
        path.write_text(exp.to_toml())
        back = load_experiment(str(path), robots)
        assert back == exp and back.hash == exp.hash and back.layout == exp.layout


@pytest.mark.parametrize("body, needle", [
    ('preset = "darwin-e16"\n[gait]\nx_move = 10.0\n', "gait = '[gait]': a section only with controller.kind = 'walking-engine'"),
    ('preset = "darwin-walk"\n[gait]\nevolve = ["x_move", "speed"]\n', "gait.evolve"),
    ('preset = "darwin-walk"\n[gait]\nperiod_ms = 50.0\n', "gait.period_ms = 50.0: a number >= 300.0 and <= 1200.0"),
    ('preset = "darwin-walk"\n[gait]\nbalance = 1\n', "gait.balance = 1: true or false"),
    ('preset = "darwin-walk"\n[controller]\noutputs = ["Neck"]\n', "controller.outputs = 'Neck': a servo the walking engine drives"),
    ('preset = "darwin-walk"\n[controller]\ninputs = ["LegUpperR"]\n', "controller.inputs = 'LegUpperR': a sensor"),
])
def test_a_bad_gait_setting_is_refused_naming_it(robots, tmp_path, body, needle):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(ConfigError) as err:
        load_experiment(str(path), robots)
    assert needle in str(err.value)


def test_a_run_written_before_the_servo_settings_replays_with_the_servo_of_then(tmp_path):
    """Run directories hold their experiment whole; one written before the servo had settings
    lacks them, and was simulated with PyBullet's stiff position motor: it loads with that."""
    from evofarm.common.experiment import SERVO_BEFORE_SETTINGS
    from evofarm.server.run_store import RunStore
    from evofarm.server.runner import load_run_experiment, settings_note

    text = load_experiment("darwin-e16", catalog()).to_toml()
    old = "\n".join(line for line in text.splitlines()
                    if not line.startswith(tuple(SERVO_BEFORE_SETTINGS)))
    old = old.replace("substeps = 2", "substeps = 3").replace("solver_iterations = 50", "solver_iterations = 15")
    (tmp_path / "experiment.toml").write_text(old.replace('hold = "servo"', 'hold = "fixed"'))
    exp = load_run_experiment(RunStore(tmp_path))
    assert {k: getattr(exp.simulation, k) for k in SERVO_BEFORE_SETTINGS} == SERVO_BEFORE_SETTINGS
    note = settings_note(exp)
    assert "servo_gain 62.5 (today 10.0)" in note and "solver_iterations 15 (today 50)" in note
    (tmp_path / "experiment.toml").write_text(text)  # today's file: today's servo, nothing to say
    assert load_run_experiment(RunStore(tmp_path)).simulation.servo_gain == 10.0
    assert settings_note(load_run_experiment(RunStore(tmp_path))) is None


def test_network_timings_are_not_part_of_the_experiments_identity(robots):
    exp = load_experiment("darwin-e16", robots)
    slower = replace(exp, farm=replace(exp.farm, pong_timeout_s=60.0, ping_interval_s=5.0))
    assert slower.hash == exp.hash and slower.layout == exp.layout
    other = replace(exp, fitness=replace(exp.fitness, h_min=0.2))
    assert other.hash != exp.hash


@pytest.mark.parametrize("body, needle", [
    ('preset = "darwin-e16"\n[evolution]\ninit = "around"\n', "controller ctrnn has no start genome"),
    ('preset = "rhythm-radial-1dof"\n[evolution]\ninit = "start"\n', "strategy afpo draws its own"),
])
def test_a_first_population_the_run_cannot_have_is_refused_before_its_directory_is_made(tmp_path, body, needle):
    done = _cli("server", write(tmp_path, body), "--run-dir", str(tmp_path / "run"), "--listen",
                f"tcp/127.0.0.1:{free_port()}")
    assert done.returncode == 2 and "evolution.init" in done.stderr and needle in done.stderr
    assert done.stderr.count("\n") == 1 and not (tmp_path / "run").exists()


def test_a_file_that_changes_the_controller_kind_leaves_out_the_presets_sections_of_the_old_kind(tmp_path):
    """A recording of the NAO's teaching gait starts from its walking-engine preset: its [gait]
    goes, its robot, servos and settings stay; a [gait] the file itself gives is still refused."""
    f = tmp_path / "kf.toml"
    f.write_text('preset = "nao-walk"\n[controller]\nkind = "keyframes"\ninputs = []\n')
    exp = load_experiment(str(f), catalog())
    assert exp.robot.name == "nao" and exp.controller.outputs == load_experiment("nao-walk", catalog()).controller.outputs
    assert exp.simulation.substeps == 4 and exp.gait == type(exp.gait)()
    f.write_text('preset = "nao-walk"\n[controller]\nkind = "keyframes"\ninputs = []\n[gait]\nx_move = 10.0\n')
    with pytest.raises(ConfigError, match=r"\[gait\]"):
        load_experiment(str(f), catalog())


@pytest.mark.parametrize("args", [["presets"], ["presets", "darwin-e16"], ["presets", "--help"]])
def test_a_command_that_prints_into_a_closed_pipe_exits_quietly(args):
    """`evofarm presets | head -1` ended with a BrokenPipeError traceback. Here the pipe's reader is
    gone before the first byte (the hardest case: every write fails)."""
    from .farm_helpers import EVOFARM

    read, write = os.pipe()
    os.close(read)
    try:
        done = subprocess.run([EVOFARM, *args], stdout=write, stderr=subprocess.PIPE, text=True, timeout=120,
                              stdin=subprocess.DEVNULL)
    finally:
        os.close(write)
    assert done.returncode == 0 and done.stderr == "", done.stderr


def test_every_commands_help_fits_a_screen_and_ends_with_an_example():
    from evofarm.cli import EXAMPLES, build_parser

    commands = build_parser()._subparsers._group_actions[0].choices
    assert set(commands) == set(EXAMPLES)
    for name, parser in commands.items():
        text = parser.format_help()
        assert len(text.splitlines()) <= 40, (name, len(text.splitlines()))
        assert text.rstrip().splitlines()[-1] == f"example: {EXAMPLES[name]}", name
        assert EXAMPLES[name].startswith(f"evofarm {name} ")


@pytest.mark.parametrize("extra, field", [
    ('[evolution]\nstrategy = "no-such-strategy"\n', "evolution.strategy"),
    ("[evolution]\noffspring = 7\n", "evolution.offspring"),  # the ES's, on a grid experiment
    ("[evolution]\nrows = 1\n", "2x2"),  # the grid's windows; random search takes one row (below)
    ('[evolution]\nstrategy = "es"\nbins = [5]\n', "evolution.bins"),  # map-elites' own, on an ES experiment
    ('[fitness]\nversion = "no-such-fitness"\n', "fitness.version"),
])
def test_presets_file_refuses_what_run_refuses(tmp_path, extra, field):
    """`evofarm presets FILE`, the README's validator, accepted a strategy nobody has and the ES's
    settings on a grid experiment; `run` refused the first and ran the second."""
    from .farm_helpers import EVOFARM, endpoint, free_port

    path = tmp_path / "x.toml"
    path.write_text('preset = "darwin-e16"\n' + extra)
    for args in (["presets", str(path)], ["run", str(path), "--workers", "1", "--max-evaluations", "1",
                                          "--listen", endpoint(free_port()), "--run-dir", str(tmp_path / "run")]):
        done = subprocess.run([EVOFARM, *args], capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
        assert done.returncode == 2 and field in done.stderr and "Traceback" not in done.stderr, (args[0], done.stderr)
        assert not (tmp_path / "run").exists()


def test_one_row_is_a_population_for_a_strategy_without_windows(tmp_path):
    from .farm_helpers import EVOFARM

    path = tmp_path / "line.toml"
    path.write_text('preset = "darwin-e16"\n[evolution]\nstrategy = "random-search"\nrows = 1\ncols = 5\n')
    done = subprocess.run([EVOFARM, "presets", str(path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "rows = 1" in done.stdout, done.stderr


def test_a_strategys_own_settings_are_its_and_an_old_run_dirs_keys_of_the_others_are_dropped(robots, tmp_path):
    """The ES's keys belong to the ES (`exp.evolution.settings`); a run directory written before
    the strategies owned their settings holds every strategy's keys at their defaults on a grid
    experiment: it loads, and the keys that are not the grid's are no longer written."""
    def _load(tmp_path, robots, body):
        return load_experiment(write(tmp_path, 'preset = "darwin-e16"\n' + body), robots)

    es = _load(tmp_path, robots, '[evolution]\nstrategy = "es"\noffspring = 7\n')
    assert es.evolution.settings.offspring == 7 and es.evolution.settings.selection == "plus"
    old = ('[evolution]\noffspring = 100\nmix = 2\nselection = "plus"\ntau = 1.0\ninitial_sigma = 1.0\n'
           'objectives = []\nbins = [10]\ncvt_cells = 1000\nmin_upright_s = 0.0\n')
    grid = _load(tmp_path, robots, old)
    assert grid.evolution.settings is None and grid == load_experiment("darwin-e16", robots)
    assert "offspring" not in grid.to_toml() and "bins" not in grid.to_toml()
    with pytest.raises(ConfigError, match="a setting of strategy map-elites, not of grid-tournament"):
        _load(tmp_path, robots, old.replace("bins = [10]", "bins = [4]"))
