"""The toy plug-in's presets without the plug-in (EVOFARM_PLUGINS=tests.plugins.toy_presets_only):
a folder of presets that name a robot, controller, fitness and strategy nobody here registers."""

from pathlib import Path

from evofarm.common.plugins import add_presets

add_presets(Path(__file__).resolve().parents[2] / "examples" / "toy-plugin" / "evofarm_toys" / "presets")
