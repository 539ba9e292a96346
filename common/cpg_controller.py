"""Provides seed 000's programmable CPG as a controller (``controller.kind = "adaptive-cpg"``):
each driven servo follows its pool of adaptive-frequency oscillators (`adaptive_cpg`), learnt
from a recorded motion by `evofarm learn-cpg`, plus the servo's mean angle, open loop.

``[adaptive_cpg]`` holds what learning leaves: each oscillator's frequency, amplitude and phase
at the motion's start (the state the seed hands from learning to the robot's controller), and
each servo's mean (the oscillators' output has none). ``speed`` scales every frequency. Not
taught (all empty), it holds the initial pose (the experiment `learn-cpg` fills).
``fade_in_s`` blends the targets from the initial pose into the CPG's. The curvilinear walk
(Eqs. 13-15: a term on the hip yaw-pitch oscillators, Ro = AccX / R) is ``radius``: the hip
yaw-pitch pair moves in a turning rhythm of amplitude ``turn_gain / radius`` (the seed's AccX
taken as a constant), so the path curves more as the radius falls. Nothing evolves: the genome
is empty. A target outside its servo's range is clipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from . import adaptive_cpg
from .errors import ConfigError
from .open_loop import DrivenServos, OpenLoopController, PlaybackKind, check_open_loop
from .robot_info import RobotInfo
from .settings import integer, number, optional_numbers, spec

KIND = "adaptive-cpg"
# The turning rhythm, as the walking engine turns the NAO (a_move): the left hip yaw-pitch
# A (1 + sin(theta + TURN_PHASE)) in the phase theta of the right hip roll's first oscillator,
# the right one its opposite (the engine's turning gait: mean and fundamental).
TURN_REFERENCE = "RHipRoll"
TURN_PHASE = -1.59
LEG_CHAIN = ("HipYawPitch", "HipRoll", "HipPitch", "KneePitch", "AnklePitch", "AnkleRoll")


def parents(outputs: Sequence[str]) -> list[int]:
    """The seed's coupling of the pools (section 2.2.2): each leg a chain from the hip to the
    ankle (hip yaw-pitch, roll, pitch, knee, ankle pitch, ankle roll), the two hip yaw-pitch
    joints synchronised (the left follows the right), each shoulder pitch following the other
    side's hip pitch. A servo outside that scheme, or whose reference is not driven, follows
    the first servo, the root."""
    index = {n: i for i, n in enumerate(outputs)}
    out = []
    for i, name in enumerate(outputs):
        side, joint = name[:1], name[1:]
        other = {"L": "R", "R": "L"}.get(side, "")
        if joint in LEG_CHAIN[1:]:
            ref = side + LEG_CHAIN[LEG_CHAIN.index(joint) - 1]
        elif joint == "HipYawPitch" and side == "L":
            ref = "RHipYawPitch"
        elif joint == "ShoulderPitch":
            ref = other + "HipPitch"
        else:
            ref = outputs[0]
        out.append(index.get(ref, 0) if i else 0)
    return out


class CpgWiring(DrivenServos):
    def __init__(self, exp, robot: RobotInfo):
        super().__init__(exp, robot)
        c = exp.adaptive_cpg
        shape = (len(self.driven), c.oscillators)
        if not c.omega:  # not taught: the initial pose, held
            c = replace(c, omega=(0.0,) * (shape[0] * shape[1]), alpha=(0.0,) * (shape[0] * shape[1]),
                        phase=(0.0,) * (shape[0] * shape[1]), offset=tuple(self.pose[s] for s in self.driven))
        self.omega = np.array(c.omega, dtype=np.float64).reshape(shape) * c.speed
        self.alpha = np.array(c.alpha, dtype=np.float64).reshape(shape)
        self.phase = np.array(c.phase, dtype=np.float64).reshape(shape)
        self.offset = np.array(c.offset, dtype=np.float64)
        self.frame_s, self.fade_in_s = exp.simulation.frame_s, exp.adaptive_cpg.fade_in_s
        # The curvilinear walk (the seed's Eqs. 13-15): the hip yaw-pitch pair's rhythm.
        self.turn = c.turn_gain / c.radius if c.radius else 0.0
        names = list(self.driven)
        self.turn_index = [names.index(n) for n in ("LHipYawPitch", "RHipYawPitch") if n in names]
        self.turn_ref = names.index(TURN_REFERENCE) if TURN_REFERENCE in names else 0


class CpgController(OpenLoopController):
    wiring: CpgWiring

    def act(self, frame: int, readings) -> np.ndarray:
        w = self.wiring
        t = frame * w.frame_s
        q = w.offset + adaptive_cpg.playback(w.omega, w.alpha, w.phase, t)
        if w.turn and len(w.turn_index) == 2:
            j = w.turn_ref
            turn = w.turn * (1.0 + math.sin(w.phase[j, 0] + w.omega[j, 0] * t + TURN_PHASE))
            q[w.turn_index[0]] += turn
            q[w.turn_index[1]] -= turn
        q, self.last_outputs = w.clip(w.fade_in(q, t, w.fade_in_s))
        return q


@dataclass(frozen=True)
class AdaptiveCpgSection:
    oscillators: int = spec(4, integer(1, 16), "adaptive oscillators per servo (the seed: 4)")
    omega: tuple[float, ...] = spec((), optional_numbers(0.0, 1000.0),
                                    "learnt frequencies (rad/s), a row of oscillators per servo in controller.outputs "
                                    "order, flattened (evofarm learn-cpg writes them)")
    alpha: tuple[float, ...] = spec((), optional_numbers(-100.0, 100.0), "learnt amplitudes (rad), as omega")
    phase: tuple[float, ...] = spec((), optional_numbers(-10.0, 10.0), "each oscillator's phase at the motion's start (rad), as omega")
    offset: tuple[float, ...] = spec((), optional_numbers(-10.0, 10.0), "each servo's mean angle (rad)")
    speed: float = spec(1.0, number(0.0, 10.0, lo_open=True), "every frequency times this (the seed's speed change)")
    fade_in_s: float = spec(0.0, number(0.0, 60.0), "the targets move from the initial pose to the CPG's over this time (s)")
    radius: float = spec(0.0, number(-1000.0, 1000.0), "the curvilinear walk's turning radius (m; > 0 turns left, < 0 right); 0 = straight")
    turn_gain: float = spec(0.064, number(0.0, 10.0), "the hip yaw-pitch pair's turning rhythm is turn_gain / radius rad (the seed's AccX)")


class CpgKind(PlaybackKind):
    kind = KIND
    sections = {"adaptive_cpg": AdaptiveCpgSection}

    def check(self, exp, robot: RobotInfo, source: str) -> None:
        c, n = exp.adaptive_cpg, len(exp.controller.outputs)
        check_open_loop(exp, robot, source, "the adaptive CPG")
        if not (c.omega or c.alpha or c.phase or c.offset):
            return  # not taught yet: holds the initial pose
        for name in ("omega", "alpha", "phase"):
            if len(getattr(c, name)) != n * c.oscillators:
                raise ConfigError(f"adaptive_cpg.{name}", f"{len(getattr(c, name))} values",
                                  f"{n * c.oscillators}: {c.oscillators} oscillators x {n} servos "
                                  "(evofarm learn-cpg writes them)", source)
        if len(c.offset) != n:
            raise ConfigError("adaptive_cpg.offset", f"{len(c.offset)} values", f"{n}: one per servo", source)

    def maker(self, exp, robot: RobotInfo, sensors: Sequence[str]):
        wiring = CpgWiring(exp, robot)
        return wiring, lambda values: CpgController(wiring, values)

    def summary(self, exp) -> str:
        c = exp.adaptive_cpg
        return (f"adaptive CPG, {c.oscillators} oscillators on each of {len(exp.controller.outputs)} servos, "
                f"speed {c.speed:g}  {exp.robot.name}")
