"""The algorithm packages are pure: importing every module of crowd/, policy/, nav/, evaluate/ and learn/
pulls in no transport, recording or simulator package (only nodes/, bus/ and physics/ may)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "mesa_deploy"
PURE = ("crowd", "policy", "nav", "evaluate", "learn")
IMPURE = ("zenoh", "mcap", "mcap_ros2", "rosbags", "pybullet")


def modules_of(package: str) -> list[str]:
    root = PACKAGE / package
    mods = []
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        mods.append("mesa_deploy." + ".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return mods


def test_pure_packages_import_no_zenoh_mcap_rosbags_pybullet():
    """One interpreter imports the packages one after the other and reports what each one added."""
    code = "import json, sys\nseen = {}\n"
    for package in PURE:
        mods = modules_of(package)
        assert len(mods) >= 5, package
        code += "".join(f"import {m}\n" for m in mods)
        code += f"seen[{package!r}] = sorted(m for m in sys.modules if m.split('.')[0] in {IMPURE!r})\n"
    code += "print(json.dumps(seen))\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen == {package: [] for package in PURE}


def test_the_check_sees_an_impure_import():
    """The probe itself works: a package that does import pybullet is reported."""
    code = f"import sys\nimport mesa_deploy.physics.bullet\nprint(sorted(m for m in sys.modules if m in {IMPURE!r}))\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "pybullet" in out.stdout
