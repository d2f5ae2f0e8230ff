"""Markdown tables of benchmark summaries, ours and the published numbers side by side."""

from __future__ import annotations

import math
from typing import Any

from .metrics import SUMMARY_FIELDS
from .published import PUBLISHED
from .stats import fmt_p

MAIN = ("sr", "cr", "to", "nt_s", "pl_m", "ar")  # the paper's Table I/II columns
EXTRA = ("min_gap_m", "discomfort_freq", "wz_rate", "path_irregularity_radpm", "jerk_mps3", "deviation_m")
DIGITS = {
    "sr": 2,
    "cr": 2,
    "to": 2,
    "nt_s": 2,
    "pl_m": 2,
    "ar": 4,
    "min_gap_m": 3,
    "discomfort_freq": 3,
    "wz_rate": 3,
    "path_irregularity_radpm": 3,
    "jerk_mps3": 1,
    "deviation_m": 2,
}


def fmt(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.{digits}f}"


def _head(cols: list[str]) -> list[str]:
    return ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]


def _label(key: str) -> str:
    label, unit, _ = SUMMARY_FIELDS[key]
    return label if unit == "-" else f"{label} [{unit}]"


def results_table(methods: dict[str, dict]) -> str:
    """Our numbers: one row per method (``summary.json`` ``methods``), every summary metric."""
    keys = [*MAIN, *EXTRA]
    lines = _head(["Method", *(_label(k) for k in keys)])
    for m in methods.values():
        s = m["summary"]
        lines.append("| " + " | ".join([m["label"], *(fmt(s.get(k), DIGITS[k]) for k in keys)]) + " |")
    return "\n".join(lines)


def published_table(scenario: str, methods: dict[str, dict]) -> str | None:
    """Ours beside the published numbers of :data:`~.published.PUBLISHED` for this scenario (or None)."""
    pub = PUBLISHED.get(scenario)
    if not pub:
        return None
    src, rows = pub["source"], pub["rows"]
    cols = ["Method"]
    for k in MAIN:
        cols += [f"{SUMMARY_FIELDS[k][0]} ours", f"{SUMMARY_FIELDS[k][0]} published"]
    lines = [f"Published: {src}.", "", *_head(cols)]
    names = list(dict.fromkeys([*methods, *rows]))
    for name in names:
        ours = methods.get(name, {}).get("summary", {})
        theirs = rows.get(name, {})
        if not ours and not theirs:
            continue
        label = methods.get(name, {}).get("label") or pub.get("labels", {}).get(name, name)
        cells = [label]
        for k in MAIN:
            cells += [fmt(ours.get(k), DIGITS[k]) if ours else "not run", fmt(theirs.get(k), DIGITS[k])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def stats_table(stats: dict[str, Any], labels: dict[str, str]) -> str:
    """Mann-Whitney (paper Table III columns) and the paired test with its Holm-adjusted p per row."""
    ref = stats.get("reference")
    rows = stats.get("rows") or []
    if not rows:
        return "No statistics (fewer than two methods evaluated)."
    lines = [f"Reference: **{labels.get(ref, ref)}** vs each other method.", ""]
    lines += _head(
        ["Metric", "vs", "U", "p (MWU)", "RBC", "CLES", "paired test", "p (paired)", "p Holm (paired)"]
    )
    for r in rows:
        mw, pa = r["mwu"], r["paired"]
        lines.append(
            "| "
            + " | ".join(
                [
                    r["label"],
                    labels.get(r["baseline"], r["baseline"]),
                    fmt(mw["u"], 1),
                    fmt_p(_f(mw["p"])),
                    fmt(mw["rbc"], 3),
                    fmt(mw["cles"], 3),
                    f"{pa['test']} (n={pa['n_pairs']})",
                    fmt_p(_f(pa["p"])),
                    fmt_p(_f(r["p_holm"])),
                ]
            )
            + " |"
        )
    return "\n".join(lines)


def _f(x: Any) -> float:
    return float("nan") if x is None else float(x)
