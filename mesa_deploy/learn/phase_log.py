"""Per-phase wall time of a training run: ``phases.json``.

Each phase (``demonstrations``, ``imitation``, ``rl collection``, ``rl updates``, ``reinforcement``,
``validation``) accumulates its wall time [s], the units done of a total where it has one, and the machine's
1-minute load average sampled at every addition (mean and max), so a slow phase can be told apart from a
busy machine. The trainer stores :attr:`PhaseLog.phases` in ``train_state.pt``: a resumed run keeps
adding to the same totals.

``phases.json``::

    {"phases": {NAME: {"wall_s", "unit", "load1_samples", "load1_mean", "load1_max"[, "done", "total"]}},
     "wall_s": run wall time [s], "cpus": os.cpu_count(), ...the run's own fields}

written atomically (temporary file, then ``os.replace``) so a reader never sees half a document.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = ["PhaseLog"]


class PhaseLog:
    """Per-phase totals, written to ``path``.

    Args:
        path: the ``phases.json`` file.
        phases: totals to continue from (``{}``: a new run).
    """

    def __init__(self, path: str | Path, phases: dict[str, dict[str, Any]] | None = None) -> None:
        self.path = Path(path)
        self.phases: dict[str, dict[str, Any]] = {} if phases is None else phases

    def add(
        self,
        name: str,
        seconds: float,
        done: int | None = None,
        total: int | None = None,
        unit: str = "",
        load1: float | None = None,
    ) -> None:
        """Add ``seconds`` of wall time to phase ``name``; ``done`` of ``total`` ``unit`` s so far when given;
        ``load1`` is the 1-minute load average sample (default: the machine's now). The unit is the one
        given when the phase first appeared."""
        p = self.phases.setdefault(
            name, {"wall_s": 0.0, "unit": unit, "load1_samples": 0, "load1_mean": 0.0, "load1_max": 0.0}
        )
        p["wall_s"] = float(p["wall_s"]) + seconds
        if done is not None:
            p["done"], p["total"] = done, total
        load = os.getloadavg()[0] if load1 is None else load1
        k = int(p["load1_samples"])
        p["load1_mean"] = (float(p["load1_mean"]) * k + load) / (k + 1)
        p["load1_samples"], p["load1_max"] = k + 1, max(float(p["load1_max"]), load)

    def document(self, wall_s: float, **fields: Any) -> dict[str, Any]:
        """The ``phases.json`` document: the phases, the run's wall time, the CPU count, then ``fields``."""
        return {"phases": self.phases, "wall_s": wall_s, "cpus": os.cpu_count(), **fields}

    def write(self, wall_s: float, **fields: Any) -> None:
        """Rewrite ``path`` atomically with :meth:`document`."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(self.document(wall_s, **fields), indent=1))
        os.replace(tmp, self.path)
