"""The robot-side package installs alone: no import of mesa_deploy, a wheel with the console script and
the ament index marker (what ``pip install`` and ``colcon build`` put on the robot)."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import pytest
from conftest import WATCHDOG_PKG


def test_no_dependency_on_mesa_deploy():
    for path in (WATCHDOG_PKG / "mesa_cmd_watchdog").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])  # fmt: skip
            assert not any(n.split(".")[0] == "mesa_deploy" for n in names), path
    deps = {e.text for e in ET.parse(WATCHDOG_PKG / "package.xml").getroot() if e.tag.endswith("depend")}
    assert deps == {"rclpy", "geometry_msgs", "diagnostic_msgs", "python3-pytest"}
    assert (WATCHDOG_PKG / "resource" / "mesa_cmd_watchdog").is_file()


@pytest.mark.slow
def test_wheel_has_the_console_script_and_the_ament_marker(tmp_path):
    src = shutil.copytree(WATCHDOG_PKG, tmp_path / "src")  # setuptools builds in the tree: not in ours
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp_path), str(src)], check=True, cwd=tmp_path)  # fmt: skip
    (whl,) = tmp_path.glob("mesa_cmd_watchdog-*.whl")
    with zipfile.ZipFile(whl) as z:
        names = z.namelist()
        entry = next(n for n in names if n.endswith("entry_points.txt"))
        assert "mesa_cmd_watchdog = mesa_cmd_watchdog.node:main" in z.read(entry).decode()
    assert any(n.endswith("share/ament_index/resource_index/packages/mesa_cmd_watchdog") for n in names)
    assert any(n.endswith("share/mesa_cmd_watchdog/package.xml") for n in names)
    assert "mesa_cmd_watchdog/core.py" in names and "mesa_cmd_watchdog/node.py" in names
