"""Provides the line of a population: the individuals waiting to be handed out for evaluation,
in order, and those out. Individuals join at the back as they are made; one whose evaluation
was lost or handed back goes in again before every younger one."""

from __future__ import annotations

import bisect
from collections import deque
from typing import Iterable


class Line:
    def __init__(self, waiting: Iterable[int] = ()):
        self.waiting: deque[int] = deque(waiting)  # ids, in the order they go out
        self.out: set[int] = set()  # ids handed out and not yet told

    def hand_out(self) -> int | None:
        """The next id to evaluate (now out), or None when none waits."""
        if not self.waiting:
            return None
        ind_id = self.waiting.popleft()
        self.out.add(ind_id)
        return ind_id

    def hand_back(self, ind_id: int) -> None:
        """Puts an id that is out back in line before every younger one. Individuals are made
        and handed out in the order of their ids, so the line keeps that order: ids handed back
        together go out again in the order they first went out, and a run of one worker is the
        same whenever its tasks come back.

        Raises:
            KeyError: the id is not out.
        """
        if ind_id not in self.out:
            raise KeyError(f"individual {ind_id} is not out for evaluation")
        self.out.discard(ind_id)
        self.waiting.insert(bisect.bisect_left(self.waiting, ind_id), ind_id)

    def hand_back_all(self) -> None:
        """Every id that is out goes back to the front of the line."""
        for ind_id in sorted(self.out, reverse=True):
            self.waiting.appendleft(ind_id)
        self.out.clear()

    def leave(self, ind_id: int) -> None:
        """A result came for this id: it leaves the line, out or waiting (a result may come for
        an individual that was handed back meanwhile)."""
        self.out.discard(ind_id)
        if ind_id in self.waiting:
            self.waiting.remove(ind_id)

    def join(self, ids: Iterable[int]) -> None:
        self.waiting.extend(ids)

    def busy(self) -> bool:
        """Whether any id waits or is out (a generational strategy steps only when none does)."""
        return bool(self.waiting or self.out)

    def state(self) -> list[int]:
        """The line as a checkpoint keeps it: the ids out count as waiting, first (their leases
        die with the server that gave them)."""
        return sorted(self.out) + list(self.waiting)
