"""A plug-in package for evofarm, the whole of it: a robot, a controller kind, a fitness, a
strategy and a preset, each registered on import. Installed (`pip install examples/toy-plugin`),
its entry point in the `evofarm.plugins` group makes every evofarm process import it; without
installing, `EVOFARM_PLUGINS=evofarm_toys` with this folder on PYTHONPATH does the same."""

from pathlib import Path

from evofarm.common.plugins import add_presets

from . import controller, fitness, robot, strategy  # noqa: F401  (each registers itself)

add_presets(Path(__file__).parent / "presets")
