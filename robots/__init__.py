"""Provides the robot models, by the name experiments give them (``robot.name``): `ROBOTS` is
the registry (a new robot is a module here, or a plug-in: `evofarm.common.plugins`, that adds
a `RobotModel` to it)."""

from __future__ import annotations

from typing import Mapping

from evofarm.common import plugins
from evofarm.common.robot_info import RobotInfo, RobotModel

from . import darwin_op, nao, quadrupeds, spdog

ROBOTS: plugins.Registry[RobotModel] = plugins.Registry("robot.name", {darwin_op.NAME: darwin_op.MODEL, **{m.name: m for m in quadrupeds.MODELS},
                                 spdog.NAME: spdog.MODEL, nao.NAME: nao.MODEL})


def load(spec: str):
    """An experiment (preset name or TOML path) validated against the robots there are."""
    from evofarm.common.experiment import load_experiment

    return load_experiment(spec, catalog())


def catalog() -> Mapping[str, RobotInfo]:
    """Robot name -> `RobotInfo` of every robot there is (the experiment validator's view)."""
    plugins.load()
    return {name: model.info for name, model in ROBOTS.items()}
