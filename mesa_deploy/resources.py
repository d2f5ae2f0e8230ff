"""Where the shipped data files are: maps, simulation scenarios, robot URDFs and trained models.

The repository keeps the data in top-level folders (``maps/``, ``sim/``, ``robots/``) beside the package;
a built wheel carries copies of them under ``mesa_deploy/_data/`` (see ``setup.py``). Every lookup of a
shipped file goes through this module, which prefers the installed copy (``importlib.resources``) and
falls back to the source tree, so the same code runs from a checkout, an editable install and a wheel.

>>> shipped_map("corridor").name
'corridor.yaml'
>>> scenario_file("corridor").parent.name
'sim'
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

__all__ = [
    "DATA_FOLDERS",
    "data_dir",
    "models_dir",
    "runs_dir",
    "scenario_file",
    "shipped_map",
    "source_root",
    "urdf_file",
]

#: top-level folders of the repository that are shipped with the package (wheel: ``mesa_deploy/_data/NAME``)
DATA_FOLDERS = ("maps", "sim", "robots")

_PACKAGE_DIR = Path(__file__).resolve().parent


def source_root() -> Path | None:
    """The repository checkout this package is imported from, or None for an installed wheel."""
    root = _PACKAGE_DIR.parent
    return root if (root / "pyproject.toml").is_file() and (root / "maps").is_dir() else None


def data_dir(name: str) -> Path:
    """The folder of shipped data ``name`` (one of :data:`DATA_FOLDERS`).

    Raises:
        ValueError: ``name`` is not a shipped folder.
        FileNotFoundError: neither the installed copy nor the source tree has it (a broken install).
    """
    if name not in DATA_FOLDERS:
        raise ValueError(f"data folder {name!r} is not shipped; one of {DATA_FOLDERS}")
    installed = importlib.resources.files("mesa_deploy") / "_data" / name
    if installed.is_dir():
        return Path(str(installed))
    root = source_root()
    if root is not None:
        return root / name
    raise FileNotFoundError(f"mesa_deploy/_data/{name} is missing from the installed package (reinstall it)")


def shipped_map(name: str) -> Path:
    """``"corridor"`` → the map_server YAML ``maps/corridor.yaml``."""
    return data_dir("maps") / f"{name}.yaml"


def scenario_file(name: str) -> Path:
    """``"corridor"`` → the simulation scenario ``sim/corridor.yaml``."""
    return data_dir("sim") / f"{name}.yaml"


def urdf_file(file_name: str) -> Path:
    """``"burger.urdf"`` → ``robots/turtlebot3_urdf/burger.urdf``."""
    return data_dir("robots") / "turtlebot3_urdf" / file_name


def models_dir() -> Path:
    """The shipped trained models, ``mesa_deploy/models/NAME/best.pt`` (package data in every install)."""
    return _PACKAGE_DIR / "models"


def runs_dir() -> Path:
    """Where training and stack runs go by default: ``runs/`` of the checkout, else of the current folder."""
    root = source_root()
    return (root if root is not None else Path.cwd()) / "runs"
