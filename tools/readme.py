"""Regenerate the README's generated blocks from their sources.

``results``: the headline benchmark table, copied from the generated ``docs/benchmark.md`` (which
``mesa-deploy report`` writes): success, collision and timeout rates and the time of successes of every
method on the 500 grouped-10 and grouped-15 test episodes.

``stack``: the deployment stack's per-map table, a selection of the columns of the generated
``docs/stack-benchmark.md`` (``tools/bench/stack_benchmark.py`` writes it).

``demo`` (only with ``--demo``): the episode summary that ``make demo`` prints, from a fresh run of
``mesa-deploy sim --map corridor`` (about a minute and a half of wall time).

    python tools/readme.py            # rewrite the results block
    python tools/readme.py --demo     # also run the demo and rewrite its block
    python tools/readme.py --check    # exit 1 if the README's results or stack block is stale (used by the tests)
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BENCHMARK = ROOT / "docs" / "benchmark.md"
SCENARIOS = (("grouped-10", "10 humans"), ("grouped-15", "15 humans"))
COLUMNS = ("SR", "CR", "TO", "NT [s]")
STACK_BENCHMARK = ROOT / "docs" / "stack-benchmark.md"
STACK_COLUMNS = ("map", "episodes", "SR", "collisions (episodes)", "median time of successes [s]", "÷ straight-line floor",
                 "loc. mean / max [m]", "det. P / R visible / R all", "wz events / ep.")  # fmt: skip


def marker(name: str) -> tuple[str, str]:
    return f"<!-- {name}:begin (tools/readme.py) -->", f"<!-- {name}:end -->"


def ours_table(benchmark: str, scenario: str) -> dict[str, dict[str, str]]:
    """``{method: {column: cell}}`` of the "Ours" table of ``## scenario`` in benchmark.md."""
    section = benchmark.split(f"\n## {scenario}\n", 1)
    if len(section) != 2:
        raise SystemExit(f"error: {BENCHMARK}: no section '## {scenario}'")
    body = section[1].split("\n## ", 1)[0].split("Ours:", 1)[-1].strip()
    rows = []
    for line in body.splitlines():  # the first table after "Ours:" (the published numbers follow it)
        if not line.startswith("|"):
            break
        rows.append(line)
    if len(rows) < 3:
        raise SystemExit(f"error: {BENCHMARK}: section '## {scenario}' has no 'Ours' table")
    header = [c.strip() for c in rows[0].strip("|").split("|")]
    table = {}
    for line in rows[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        table[cells[0]] = dict(zip(header, cells, strict=True))
    return table


def results_block(benchmark: str) -> str:
    tables = {name: ours_table(benchmark, name) for name, _ in SCENARIOS}
    methods = list(tables[SCENARIOS[0][0]])
    head = ["method"] + [f"{col} ({label})" for _, label in SCENARIOS for col in COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in methods:
        cells = [m] + [tables[name].get(m, {}).get(col, "–") for name, _ in SCENARIOS for col in COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def stack_block(report: str) -> str:
    """The per-map table of docs/stack-benchmark.md, :data:`STACK_COLUMNS` only."""
    rows = [line for line in report.splitlines() if line.startswith("| map | episodes |")]
    if not rows:
        raise SystemExit(f"error: {STACK_BENCHMARK}: no per-map table ('| map | episodes | ...')")
    lines = report.splitlines()
    i = lines.index(rows[0])
    header = [c.strip() for c in lines[i].strip("|").split("|")]
    missing = [c for c in STACK_COLUMNS if c not in header]
    if missing:
        raise SystemExit(f"error: {STACK_BENCHMARK}: the per-map table has no column {missing}")
    keep = [header.index(c) for c in STACK_COLUMNS]
    labels = [{"collisions (episodes)": "collisions"}.get(c, c) for c in STACK_COLUMNS]
    out = ["| " + " | ".join(labels) + " |", "|" + "---|" * len(STACK_COLUMNS)]
    for line in lines[i + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        cells[header.index("collisions (episodes)")] = cells[header.index("collisions (episodes)")].split(
            " ("
        )[0]
        out.append("| " + " | ".join(cells[k] for k in keep) + " |")
    return "\n".join(out)


def demo_block() -> str:
    with tempfile.TemporaryDirectory(prefix="mesa-readme-") as tmp:
        out = subprocess.run(
            [
                str(Path(sys.executable).with_name("mesa-deploy")),
                "sim",
                "--map",
                "corridor",
                "--episodes",
                "1",
                "--run-dir",
                tmp,
                "--no-record",
            ],
            capture_output=True,
            text=True,
            check=False,
            cwd=ROOT,
        )
    lines = out.stdout.splitlines()
    start = next((i for i, line in enumerate(lines) if line.lstrip().startswith("ep ")), None)
    if out.returncode not in (0, 1) or start is None:
        raise SystemExit(
            f"error: the demo failed (rc {out.returncode}):\n{out.stdout[-2000:]}{out.stderr[-2000:]}"
        )
    keep = [line for line in lines[start:] if not line.startswith(("recording:", "logs:"))]
    return "```\n" + "\n".join(keep).rstrip() + "\n```"


def replace_block(text: str, name: str, body: str) -> str:
    begin, end = marker(name)
    pattern = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.DOTALL)
    if not pattern.search(text):
        raise SystemExit(f"error: {README}: no '{begin}' … '{end}' block")
    return pattern.sub(lambda _: f"{begin}\n{body}\n{end}", text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--demo", action="store_true", help="also run the demo and rewrite its summary block")
    p.add_argument("--check", action="store_true", help="only check that the results block is current")
    a = p.parse_args(argv)
    text = README.read_text()
    new = replace_block(text, "results", results_block(BENCHMARK.read_text()))
    new = replace_block(new, "stack", stack_block(STACK_BENCHMARK.read_text()))
    if a.check:
        if new != text:
            print(
                f"{README}: the results or stack block differs from {BENCHMARK} / {STACK_BENCHMARK}; "
                "run python tools/readme.py"
            )
            return 1
        return 0
    if a.demo:
        new = replace_block(new, "demo", demo_block())
    if new != text:
        README.write_text(new)
        print(f"wrote {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
