"""glibc allocator tuning (mesa_deploy/malloc_tuning.py): applied once, accepted by glibc on Linux."""

from __future__ import annotations

import subprocess
import sys

import pytest

from mesa_deploy import malloc_tuning


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc only")
def test_tune_is_accepted_and_idempotent():
    # in a fresh interpreter, so the result does not depend on which test ran first
    code = "from mesa_deploy import malloc_tuning as m; print(m.tune(), m.tune(), m._done)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["True", "True", "True"]


def test_thresholds_are_ordered():
    # trimming below the mmap threshold would hand a just-freed heap block back to the kernel
    assert malloc_tuning.TRIM_THRESHOLD_BYTES >= malloc_tuning.MMAP_THRESHOLD_BYTES > 1 << 20
