"""pybullet, imported once without its build-time banner.

``import pybullet`` writes "pybullet build time: …" to the process's stderr (file descriptor 2, from C).
That line would stand before the one-line ``error: …`` of a failed ``mesa-deploy sim`` and in every node
log, so the import runs with descriptor 2 pointed at /dev/null; an import error still propagates.
Modules use ``from .bullet import p``.
"""

from __future__ import annotations

import os
import sys


def _import_quietly():
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 2)
        finally:
            os.close(devnull)
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


p = _import_quietly()
