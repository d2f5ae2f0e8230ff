"""The package installs as a plain wheel and runs from any folder with the data it ships.

The wheel is built from a copy of the working tree (so the build leaves nothing in the checkout), installed
with ``--no-deps`` into a fresh virtual environment that borrows this environment's site-packages for the
dependencies (through a ``.pth`` line: torch is not installed twice), and run from an empty folder.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP = shutil.ignore_patterns(
    ".git",
    ".venv",
    "runs",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".hypothesis",
    ".pytest_cache",
    ".ruff_cache",
    "*.whl",
    "*.mcap",
)

PROBE = """
import json, mesa_deploy, mesa_deploy.resources as r
from mesa_deploy.nodes.map import resolve_map
from mesa_deploy.nav.map_file import load_map
from mesa_deploy.physics.scenario import load_sim
from mesa_deploy.physics.robot import BURGER
from mesa_deploy.policy.stack_policy import default_checkpoint
sim = load_sim("corridor")
print(json.dumps({"package": mesa_deploy.__file__, "source_root": r.source_root() is None,
    "map": str(resolve_map("corridor")), "map_cells": int(load_map(resolve_map("corridor")).data.size),
    "sim": sim.source, "sim_map": str(sim.map_path()), "urdf": BURGER.urdf_path.is_file(),
    "model": str(default_checkpoint())}))
"""


def run(cmd: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    out = subprocess.run(cmd, check=False, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{cmd}: rc {out.returncode}\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
    return out


@pytest.mark.slow
def test_wheel_installs_and_runs_from_another_folder(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=SKIP)
    run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            ".",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path / "dist"),
        ],
        cwd=src,
    )
    (wheel,) = (tmp_path / "dist").glob("mesa_deploy-*.whl")

    venv = tmp_path / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    py = venv / "bin" / "python"
    purelib = Path(
        run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp_path
        ).stdout.strip()
    )
    (purelib / "_borrowed_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(py),
            "install",
            "-q",
            "--no-deps",
            "--no-index",
            str(wheel),
        ],
        cwd=tmp_path,
    )

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    probe = json.loads(run([str(py), "-c", PROBE], cwd=elsewhere).stdout.strip().splitlines()[-1])
    data = purelib / "mesa_deploy" / "_data"
    assert Path(probe["package"]).is_relative_to(purelib)  # the wheel, not the checkout
    assert probe["source_root"]
    assert probe["map"] == str(data / "maps" / "corridor.yaml") and probe["map_cells"] > 0
    assert probe["sim"] == str(data / "sim" / "corridor.yaml")
    assert Path(probe["sim_map"]).resolve() == (data / "maps" / "corridor.yaml").resolve()
    assert probe["urdf"]
    assert probe["model"] == str(purelib / "mesa_deploy" / "models" / "mesa-tb3" / "best.pt")

    cli = venv / "bin" / "mesa-deploy"
    assert "--map" in run([str(cli), "sim", "--help"], cwd=elsewhere).stdout
    out = run(
        [
            str(cli),
            "crowd",
            "render",
            "--scenario",
            "grouped-10",
            "--n-humans",
            "3",
            "--time-limit",
            "2",
            "--size",
            "96",
            "--no-progress",
            "--out",
            "episode.png",
        ],
        cwd=elsewhere,
    )
    assert (elsewhere / "episode.png").stat().st_size > 0, out.stdout
