"""Output paths checked before any work starts: a command that cannot write its result says so first.

``writable_dir(path, flag)`` creates the folder (with parents) and writes and removes a probe file in
it; ``writable_file(path, flag)`` does that for the file's folder and refuses a folder in the file's
place. Either raises :class:`~mesa_deploy.errors.ConfigError` naming the flag, the path and the
reason (permissions, a file in the way, a read-only or full file system), which the CLI prints as
``error: ...`` (no traceback, nothing computed in vain).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import ConfigError


def writable_dir(path: str | Path, flag: str) -> Path:
    """``path`` as a folder this process can write in (created if missing)."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise ConfigError(f"{flag} {path}: output folder is not writable ({exc.strerror or exc})") from exc
    return path


def writable_file(path: str | Path, flag: str) -> Path:
    """``path`` as a file this process can create or replace (its folder is created if missing)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a folder; give a file name")
    writable_dir(path.parent if str(path.parent) else Path("."), flag)
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(f"{flag} {path}: output file is not writable (permission denied)")
    return path
