"""Provides a worker's experiments: each fetched from its farm once by hash, checked against
that hash, and given one evaluator (a PyBullet world) that all its evaluations share."""

from __future__ import annotations

import tomllib
from typing import Any, Callable

from evofarm.common import keys, wire
from evofarm.common.errors import ConfigError, EvofarmError
from evofarm.common.experiment import Experiment, experiment_from_dict
from evofarm.robots import catalog

from .evaluation import Evaluator


class UnloadableExperiment(EvofarmError):
    """A farm's experiment that this evofarm cannot load."""


class Experiments:
    """Experiments by hash and their evaluators.

    Args:
        query: ``query(key, payload)`` -> the decoded reply or None (the worker's query helper).
    """

    def __init__(self, query: Callable[[str, bytes], dict[str, Any] | None]):
        self.query = query
        self.by_hash: dict[str, Experiment] = {}
        self.evaluators: dict[str, Evaluator] = {}

    def get(self, farm: str, digest: str) -> Experiment:
        """The experiment of that hash, asked of ``farm`` the first time.

        Raises:
            UnloadableExperiment: this evofarm lacks a field, preset or plug-in it names.
            EvofarmError: the farm sent none, or one of another hash.
        """
        exp = self.by_hash.get(digest)
        if exp is not None:
            return exp
        answer = self.query(keys.of(farm, "experiment"), wire.encode("get_experiment", hash=digest))
        if answer is None or answer["type"] != "experiment":
            raise EvofarmError(f"farm {farm} did not send experiment {digest}")
        try:
            exp = experiment_from_dict(tomllib.loads(answer["toml"]), catalog(), source=f"{farm}:{digest}")
        except ConfigError as err:  # a farm of another evofarm (a field, preset or plug-in this one lacks)
            raise UnloadableExperiment(str(err)) from None
        if exp.hash != digest:
            raise EvofarmError(f"experiment from farm {farm} hashes to {exp.hash}, not {digest}")
        self.by_hash[digest] = exp
        return exp

    def evaluator(self, exp: Experiment) -> Evaluator:
        ev = self.evaluators.get(exp.hash)
        if ev is None:
            ev = self.evaluators[exp.hash] = Evaluator(exp)
        return ev

    def close(self) -> None:
        for ev in self.evaluators.values():
            ev.close()
