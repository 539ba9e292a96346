"""Presets shipped by a plug-in (EVOFARM_PLUGINS=tests.plugins.toy_presets): the folder beside
this file. `toy-walk` needs the toy robot, controller, fitness and strategy plug-ins too."""

from pathlib import Path

from evofarm.common.plugins import add_presets

add_presets(Path(__file__).parent / "presets")
