"""The deploy/ files: every Zenoh configuration loads, the compose file and the Kubernetes
manifests have the expected shape (and the compose file validates where `docker compose`
exists), the systemd units start the right commands, the image copies every package folder,
and no project code uses pickle."""

from __future__ import annotations

import configparser
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest
import yaml
import zenoh

ROOT = Path(__file__).resolve().parent.parent
DEPLOY = ROOT / "deploy"


@pytest.mark.parametrize("path", sorted(DEPLOY.rglob("*.json5")), ids=lambda p: str(p.relative_to(DEPLOY)))
def test_every_zenoh_configuration_loads(path):
    conf = zenoh.Config.from_file(str(path))
    mode = conf.get_json("mode")
    assert mode in ('"router"', '"client"')
    if "router" in path.parent.name:
        assert conf.get_json("scouting/multicast/enabled") == "false", "no multicast scouting across a lab"


def test_the_compose_file_has_a_router_a_server_with_a_volume_and_scalable_workers():
    path = DEPLOY / "compose" / "compose.yaml"
    doc = yaml.safe_load(path.read_text())
    services = doc["services"]
    assert {"router", "server", "worker"} <= set(services)
    assert services["router"]["ports"] == ["7447:7447"]
    assert any(v.startswith("runs:/runs") for v in services["server"]["volumes"])
    assert "runs" in doc["volumes"]
    assert "ports" not in services["worker"] and "container_name" not in services["worker"], "scalable"
    for name in ("server", "worker"):
        assert "tcp/router:7447" in services[name]["command"]
    if shutil.which("docker") and subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        done = subprocess.run(["docker", "compose", "-f", str(path), "config", "-q"], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr


def test_the_kubernetes_manifests_parse_with_the_expected_kinds():
    docs = [d for d in yaml.safe_load_all((DEPLOY / "kubernetes" / "evofarm.yaml").read_text()) if d]
    kinds = sorted((d["kind"], d["metadata"]["name"]) for d in docs)
    assert kinds == [("Deployment", "evofarm-router"), ("Deployment", "evofarm-worker"), ("Namespace", "evofarm"),
                     ("Service", "evofarm-router"), ("StatefulSet", "evofarm-server")]
    by_name = {(d["kind"], d["metadata"]["name"]): d for d in docs}
    server = by_name["StatefulSet", "evofarm-server"]["spec"]
    assert server["replicas"] == 1 and server["volumeClaimTemplates"][0]["metadata"]["name"] == "runs"
    assert server["template"]["spec"]["containers"][0]["volumeMounts"][0]["mountPath"] == "/runs"
    assert by_name["Deployment", "evofarm-router"]["spec"]["template"]["spec"]["containers"][0]["ports"][0]["containerPort"] == 7447
    assert by_name["Service", "evofarm-router"]["spec"]["ports"][0]["port"] == 7447
    worker_args = by_name["Deployment", "evofarm-worker"]["spec"]["template"]["spec"]["containers"][0]["args"]
    assert worker_args[0] == "worker" and "tcp/evofarm-router:7447" in worker_args


@pytest.mark.parametrize("unit,command", [("evofarm-server.service", "evofarm server"),
                                          ("evofarm-worker.service", "evofarm worker --procs")])
def test_the_systemd_units_start_the_farm(unit, command):
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.read(DEPLOY / "systemd" / unit)
    assert {"Unit", "Service", "Install"} <= set(parser.sections())
    assert command in parser["Service"]["ExecStart"]
    assert parser["Service"]["KillSignal"] == "SIGTERM", "the clean stop: checkpoint, tasks handed back"


def test_the_image_copies_every_package_folder():
    folders = {p.split("/")[0] for p in tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"].values()}
    text = (DEPLOY / "container" / "Containerfile").read_text()
    for folder in folders:
        assert f"COPY {folder} ./{folder}" in text, f"the image misses {folder}/"


def test_no_project_code_uses_pickle():
    for folder in ("common", "robots", "worker", "server", "evofarm"):
        for path in (ROOT / folder).rglob("*.py"):
            text = path.read_text()
            assert "import pickle" not in text and "from pickle" not in text, path


def test_the_wheel_installed_into_a_fresh_venv_lists_every_preset_runs_an_evaluation_and_takes_a_plug_in(tmp_path):
    """Package data that the wheel leaves out (presets, the URDF, the dashboard's stylesheet) is
    missed only by an install that is not editable: build the wheel, install it alone into a new
    venv (its dependencies seen through a path to this venv's site-packages, so nothing is
    downloaded, and without this venv's editable finder), list the presets and run one evaluation.
    Then the toy plug-in package of examples/ is installed beside it as a user would, found by
    its entry point with its preset, and uninstalled again."""
    import os
    import sys
    import sysconfig

    from evofarm.common.experiment import preset_names

    from .farm_helpers import endpoint, free_port

    root = Path(__file__).resolve().parents[1]
    wheels, venv = tmp_path / "wheels", tmp_path / "venv"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(root)],
                   check=True, capture_output=True, timeout=300, env=env)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    site = next((venv / "lib").glob("python*/site-packages"))
    (site / "evofarm-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    (wheel,) = wheels.glob("evofarm-*.whl")
    subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
                   check=True, capture_output=True, timeout=300, env=env)
    evofarm = str(venv / "bin" / "evofarm")

    def run(*args):
        return subprocess.run([evofarm, *args], capture_output=True, text=True, timeout=300, cwd=tmp_path,
                              stdin=subprocess.DEVNULL, env=env)

    where = subprocess.run([str(venv / "bin" / "python"), "-c", "import evofarm; print(evofarm.__file__)"],
                           capture_output=True, text=True, cwd=tmp_path, env=env).stdout
    assert where.startswith(str(site)), where  # the wheel's, not this checkout's
    listed = run("presets")
    assert listed.returncode == 0 and len(listed.stdout.splitlines()) == len(preset_names()), listed.stderr
    done = run("run", "darwin-e16", "--workers", "1", "--max-evaluations", "2", "--listen", endpoint(free_port()),
               "--run-dir", str(tmp_path / "run"))
    assert done.returncode == 0 and "2 evaluations reached" in done.stdout, done.stderr[-2000:]

    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels),
                    str(root / "examples" / "toy-plugin")], check=True, capture_output=True, timeout=300, env=env)
    (toys,) = wheels.glob("evofarm_toys-*.whl")
    pip = [str(venv / "bin" / "python"), "-m", "pip"]
    subprocess.run([*pip, "install", "-q", "--no-deps", "--no-index", str(toys)], check=True, capture_output=True,
                   timeout=300, env=env)
    listed = run("presets")
    assert listed.returncode == 0 and "toy-walk" in listed.stdout and listed.stderr == "", listed.stderr
    bad = tmp_path / "bad-toy.toml"  # the installed plug-in's own setting, validated as the farm's are
    bad.write_text('preset = "toy-walk"\n[toy_sines]\nperiod_s = 0.0\n')
    refused = run("presets", str(bad))
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1 and "toy_sines.period_s" in refused.stderr
    done = run("run", "toy-walk", "--workers", "1", "--max-evaluations", "4", "--listen", endpoint(free_port()),
               "--run-dir", str(tmp_path / "toy-run"))
    assert done.returncode == 0 and "4 evaluations reached" in done.stdout, done.stderr[-2000:]
    subprocess.run([*pip, "uninstall", "-q", "-y", "evofarm-toys"], check=True, capture_output=True, timeout=300, env=env)
    listed = run("presets")
    assert listed.returncode == 0 and "toy-walk" not in listed.stdout and "darwin-e16 " in listed.stdout
