"""Helpers to compare our CDR with rclpy's: plain nested values of a rosbags or an rclpy message, and
the alignment-padding byte positions of an rclpy message's CDR (plain CDR, little endian, alignment
relative to the body after the 4-byte encapsulation header, as FastCDR and rosbags write it)."""

from __future__ import annotations

import array
import dataclasses
import importlib
from typing import Any

import numpy as np

_SIZES = {"boolean": 1, "octet": 1, "char": 1, "uint8": 1, "int8": 1, "int16": 2, "uint16": 2, "wchar": 2,
          "int32": 4, "uint32": 4, "float": 4, "int64": 8, "uint64": 8, "double": 8}  # fmt: skip


def rclpy_class(msgtype: str) -> type:
    """``"sensor_msgs/msg/LaserScan"`` → the rclpy message class."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def plain(msg: Any) -> Any:
    """Nested dicts / lists / numbers of a rosbags or an rclpy message (bytes of a ``byte`` field → int)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {k: plain(getattr(msg, k)) for k in msg.get_fields_and_field_types()}
    if dataclasses.is_dataclass(msg):
        return {
            f.name: plain(getattr(msg, f.name))
            for f in dataclasses.fields(msg)
            if not f.name.startswith("__")
        }
    if isinstance(msg, (np.ndarray, array.array)):
        return [plain(x) for x in msg.tolist()]
    if isinstance(msg, (list, tuple)):
        return [plain(x) for x in msg]
    if isinstance(msg, bytes) and len(msg) == 1:
        return msg[0]
    if isinstance(msg, np.generic):
        return msg.item()
    return msg


def as_typed(msg: Any, cls: type) -> Any:
    """:func:`plain` of a rosbags message with each value cast to the width that ``cls`` (the rclpy
    class of the same type) gives its field: a ``float`` (float32) field holds ``float32(x)``."""
    return {name: _typed(getattr(msg, name), slot)
            for name, slot in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES)}  # fmt: skip


def _typed(value: Any, slot: Any) -> Any:
    from rosidl_parser import definition as d

    if isinstance(slot, d.BasicType):
        v = plain(value)
        return float(np.float32(v)) if slot.typename == "float" else v
    if isinstance(slot, d.NamespacedType):
        return as_typed(value, rclpy_class("/".join([*slot.namespaces, slot.name])))
    if isinstance(slot, (d.Array, d.UnboundedSequence, d.BoundedSequence)):
        return [_typed(v, slot.value_type) for v in value]
    return plain(value)


def padding_positions(msg: Any) -> set[int]:
    """Byte positions (in the payload, header included) that are alignment padding in ``msg``'s CDR."""
    pads: set[int] = set()
    end = _walk_msg(msg, 0, pads)
    return {p + 4 for p in pads if p < end}


def _align(pos: int, n: int, pads: set[int]) -> int:
    while pos % n:
        pads.add(pos)
        pos += 1
    return pos


def _walk_msg(msg: Any, pos: int, pads: set[int]) -> int:
    for name, slot in zip(msg.get_fields_and_field_types(), type(msg).SLOT_TYPES):
        pos = _walk(getattr(msg, name), slot, pos, pads)
    return pos


def _walk(value: Any, slot: Any, pos: int, pads: set[int]) -> int:
    from rosidl_parser import definition as d

    if isinstance(slot, d.BasicType):
        n = _SIZES[slot.typename]
        return _align(pos, n, pads) + n
    if isinstance(slot, (d.UnboundedString, d.BoundedString)):
        return _align(pos, 4, pads) + 4 + len(value.encode()) + 1
    if isinstance(slot, d.NamespacedType):
        return _walk_msg(value, pos, pads)
    if isinstance(slot, d.Array):
        for v in value:
            pos = _walk(v, slot.value_type, pos, pads)
        return pos
    if isinstance(slot, (d.UnboundedSequence, d.BoundedSequence)):
        pos = _align(pos, 4, pads) + 4
        for v in value:
            pos = _walk(v, slot.value_type, pos, pads)
        return pos
    raise TypeError(f"no CDR layout rule for {slot!r}")
