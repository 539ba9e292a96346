"""Provides the robot models and the catalog experiments name them from."""

from __future__ import annotations

from typing import Mapping

from evofarm.common.robot_info import RobotInfo


def catalog() -> Mapping[str, RobotInfo]:
    """Robot name -> `RobotInfo` of every robot evofarm ships."""
    from . import darwin_op

    return {darwin_op.NAME: darwin_op.info()}
