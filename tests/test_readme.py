"""The README's Python example runs, and its results table is the one docs/benchmark.md holds."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.DOTALL)


def test_readme_results_block_is_generated_from_the_benchmark():
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "readme.py"), "--check"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_readme_check_sees_a_stale_table(tmp_path, monkeypatch):
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import readme
    finally:
        sys.path.remove(str(ROOT / "tools"))
    stale = tmp_path / "README.md"
    stale.write_text(readme.README.read_text().replace("| MeSA | ", "| MeSA | 0", 1))
    monkeypatch.setattr(readme, "README", stale)
    assert readme.main(["--check"]) == 1


@pytest.mark.slow
def test_readme_python_example_runs(tmp_path):
    (block,) = python_blocks((ROOT / "README.md").read_text())
    out = subprocess.run(
        [sys.executable, "-c", block], cwd=tmp_path, capture_output=True, text=True, check=False, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    m = re.fullmatch(r"success (\d\.\d\d), collisions (\d\.\d\d), time (\d+\.\d\d) s", out.stdout.strip())
    assert m, out.stdout
    sr, cr, nt = (float(g) for g in m.groups())
    assert sr + cr <= 1.0 and sr >= 0.75  # MeSA succeeds in 99 % of the benchmark's grouped-10 episodes
    assert 10.0 < nt < 40.0  # 16 m at up to 1 m/s, within the 40 s limit
