"""Corrupted CDR payloads for decoder robustness tests (hypothesis draws)."""

from __future__ import annotations

from hypothesis import strategies as st


def corrupted(data: st.DataObject, good: bytes, kinds: tuple[str, ...], *, flips: tuple[int, int] = (1, 4),
              first_flip_byte: int = 0, extend: tuple[int, int] = (8, 32)) -> bytes:  # fmt: skip
    """``good`` damaged one way drawn from ``kinds``: ``random`` bytes, ``truncate``d at a random length,
    a few bytes ``flip``ped (from ``first_flip_byte`` on), or ``extend``ed by random bytes."""
    kind = data.draw(st.sampled_from(kinds))
    if kind == "random":
        return data.draw(st.binary(max_size=64))
    if kind == "truncate":
        return good[: data.draw(st.integers(0, len(good) - 1))]
    if kind == "flip":
        b = bytearray(good)
        for _ in range(data.draw(st.integers(*flips))):
            b[data.draw(st.integers(first_flip_byte, len(b) - 1))] = data.draw(st.integers(0, 255))
        return bytes(b)
    return good + data.draw(st.binary(min_size=extend[0], max_size=extend[1]))
