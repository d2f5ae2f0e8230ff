"""The answered-scan stamp of a ``cmd_vel`` sample, carried as a zenoh attachment.

In lockstep the sim applies each command to the step whose scan it answers. On Jazzy the
TwistStamped header carries that stamp; a Humble ``geometry_msgs/msg/Twist`` has no header, so the
policy node also attaches the stamp of the scan it answered to the zenoh sample (an attachment is
sample metadata beside the CDR payload, as rmw_zenoh sends its own; ROS subscribers behind
zenoh-bridge-ros2dds never see it). The sim pairs by that stamp: an extra, replayed or forged command
cannot shift the command → step mapping, and a sample without the tag is not an answer.

Format: the 8 bytes ``b"mesa/stm"`` then the stamp as a little-endian int64 [ns]; 16 bytes.
"""

from __future__ import annotations

import struct

TAG = b"mesa/stm"
_FMT = struct.Struct("<8sq")


def stamp_attachment(stamp_ns: int) -> bytes:
    """The attachment that says "this sample answers the scan stamped ``stamp_ns``"."""
    return _FMT.pack(TAG, int(stamp_ns))


def attachment_stamp(attachment: bytes | None) -> int | None:
    """The stamp in an attachment made by :func:`stamp_attachment`; None for anything else."""
    if attachment is None or len(attachment) != _FMT.size:
        return None
    tag, stamp = _FMT.unpack(attachment)
    return int(stamp) if tag == TAG else None
