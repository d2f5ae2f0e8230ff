"""Wall time of a training run and its wall-time budget (``mesa-deploy train --max-wall-min M``).

:class:`WallBudget` keeps two things:

* the run's wall time [s], summed over resumed calls: the wall time saved in ``train_state.pt`` plus the
  time since this call started (:meth:`WallBudget.elapsed`, :meth:`WallBudget.resume`);
* an optional budget for the current call (:meth:`WallBudget.start`): :meth:`WallBudget.out_of_time` turns
  true once it has passed. The trainer checks it after every imitation epoch and RL round and stops
  cleanly there (state saved, the network validated and saved), so a run stops at the first epoch or round
  boundary after the budget, never inside one.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["WallBudget"]


class WallBudget:
    """Run wall time and the current call's deadline.

    Args:
        clock: wall clock [s] (default ``time.time``).
    """

    def __init__(self, clock: Callable[[], float] = time.time) -> None:
        self._clock = clock
        self.offset_s = 0.0  # wall time of earlier calls of a resumed run [s]
        self.t0 = clock()  # when this call's share began
        self.deadline: float | None = None  # clock() at which the budget ends (None: no budget)

    def elapsed(self) -> float:
        """The run's wall time [s]: earlier calls plus this one."""
        return self.offset_s + self._clock() - self.t0

    def resume(self, wall_s: float) -> None:
        """Continue a run that had ``wall_s`` of wall time when it was saved."""
        self.offset_s, self.t0 = float(wall_s), self._clock()

    def start(self, max_wall_s: float | None) -> None:
        """Give the current call ``max_wall_s`` seconds from now (None: no budget)."""
        self.deadline = None if max_wall_s is None else self._clock() + max_wall_s

    def out_of_time(self) -> bool:
        """True once the budget of :meth:`start` has passed (never without a budget)."""
        return self.deadline is not None and self._clock() >= self.deadline
