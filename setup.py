"""Build hook: the wheel carries the repository's data folders as ``mesa_deploy/_data/{maps,sim,robots}``.

All metadata is in pyproject.toml. The data stays at the top of the repository (where the maps, scenarios and
URDFs are edited and reviewed); ``mesa_deploy.resources`` finds the installed copy or, in a checkout, the
source folders.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
DATA_FOLDERS = ("maps", "sim", "robots")  # = mesa_deploy.resources.DATA_FOLDERS


class BuildPyWithData(build_py):
    """``build_py`` that also copies the data folders into the built package."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:  # an editable install reads the source folders directly
            return
        target = Path(self.build_lib) / "mesa_deploy" / "_data"
        for name in DATA_FOLDERS:
            shutil.copytree(ROOT / name, target / name, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithData})
