"""Saved benchmark results: ``episodes.csv`` (one row per method × seed) and ``summary.json``.

``summary.json`` holds the spec (scenario, world, seeds, methods with checkpoint SHA-256), its fingerprint,
per-method summaries (:func:`~.metrics.summarize`), the outcome lists (which seeds collided / timed out),
the statistics (:func:`~.stats.compare`, reference = MeSA when evaluated) and the run's wall time. Floats
are written with ``repr`` precision, so a reloaded table is bit-identical to the computed one.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from .methods import LABELS
from .metrics import EPISODE_COLUMNS, outcome_lists, summarize
from .runner import EvalResult
from .stats import compare

INT_COLUMNS = {"seed", "success", "collision", "timeout", "steps", "discomfort_steps", "wz_steps"}


def reference_method(names: list[str]) -> str | None:
    """The statistics' reference: MeSA when present, else the first learned method, else the first method."""
    for name in ("mesa", "sarl", "lstm_rl", "cam_rl", "cadrl", "mesa_head"):
        if name in names:
            return name
    return names[0] if names else None


def statistics(columns: dict[str, dict[str, np.ndarray]]) -> dict[str, Any]:
    names = list(columns)
    ref = reference_method(names)
    if ref is None or len(names) < 2:
        return {"reference": ref, "rows": []}
    others = {n: c for n, c in columns.items() if n != ref}
    return {"reference": ref, "rows": compare(ref, columns[ref], others)}


def _clean(x: Any) -> Any:
    """NaN/inf -> None for strict JSON."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def summary_dict(result: EvalResult, command: str = "") -> dict[str, Any]:
    spec = result.spec
    methods = {}
    desc = spec.describe()
    for m, d in zip(spec.methods, desc["methods"]):
        cols = result.columns[m.name]
        methods[m.name] = {
            "label": LABELS.get(m.name, m.name),
            "checkpoint": d["checkpoint"],
            "sha256": d["sha256"],
            "summary": summarize(cols),
            "outcomes": outcome_lists(cols),
        }
    return _clean(
        {
            "format": "mesa-deploy/eval",
            "command": command,
            "spec": desc,
            "fingerprint": spec.fingerprint(),
            "methods": methods,
            "statistics": statistics(result.columns),
            "wall_s": result.wall_s,
            "backend": result.backend,
            "workers": result.workers,
        }
    )


def save_results(result: EvalResult, out_dir: str | Path, command: str = "") -> Path:
    """Write ``episodes.csv`` and ``summary.json`` into ``out_dir`` (created); returns the folder."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "episodes.csv.tmp"
    with tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", *EPISODE_COLUMNS])
        for name, cols in result.columns.items():
            for i in range(len(cols["seed"])):
                row = [name]
                for k in EPISODE_COLUMNS:
                    v = cols[k][i]
                    row.append(v if isinstance(v, str) else (int(v) if k in INT_COLUMNS else repr(float(v))))
                w.writerow(row)
    os.replace(tmp, out / "episodes.csv")
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(summary_dict(result, command), indent=1))
    os.replace(tmp, out / "summary.json")
    return out


def load_columns(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """``episodes.csv`` -> {method: {column: array}} (methods in file order)."""
    path = Path(path)
    try:
        rows = list(csv.DictReader(path.open()))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read results ({exc.strerror or exc})") from exc
    if rows and set(rows[0]) != {"method", *EPISODE_COLUMNS}:
        raise ConfigError(f"{path}: columns {sorted(rows[0])} are not those of an episodes.csv")
    out: dict[str, dict[str, list]] = {}
    for r in rows:
        cols = out.setdefault(r["method"], {k: [] for k in EPISODE_COLUMNS})
        for k in EPISODE_COLUMNS:
            cols[k].append(r[k])
    conv = {}
    for name, cols in out.items():
        conv[name] = {
            k: (
                np.array(v, dtype=object)
                if k == "outcome"
                else np.array(v, dtype=np.int64)
                if k in INT_COLUMNS
                else np.array(v, dtype=float)
            )
            for k, v in cols.items()
        }
    return conv


def load_summary(folder: str | Path) -> dict[str, Any] | None:
    """``summary.json`` of a results folder, or None when there is none (or it is unreadable)."""
    path = Path(folder) / "summary.json"
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) and data.get("format") == "mesa-deploy/eval" else None
