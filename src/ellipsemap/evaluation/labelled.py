"""Real scans with hand-labelled legs (``data/real/labelled/``): ROS bags holding a
``sensor_msgs/LaserScan`` topic and a ``geometry_msgs/PoseArray`` topic of the legs in each scan
(laser frame, marked on the leg's visible surface).

A label message carries no stamp of its own (zero in the recordings): it belongs to the scan
that follows it in the bag, as the recording tool wrote them in pairs. A label whose stamp is
set is matched to the scan of that stamp instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ellipsemap.runtime.frames import ScanFrame
from ellipsemap.runtime.ros.messages import laser_scan_to_frame, stamp_of


@dataclass(frozen=True)
class LabelledScan:
    frame: ScanFrame
    legs: np.ndarray  # (n, 2) marks in the sensor frame (m)


def read_labelled(path, scan_topic: str, label_topic: str) -> list[LabelledScan]:
    """Every scan of ``path`` that has a label message, in recording order."""
    from rosbags.highlevel import AnyReader  # the replay extra
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"labelled recording {path} does not exist (see data/real/labelled/)")
    out: list[LabelledScan] = []
    with AnyReader([path], default_typestore=get_typestore(Stores.LATEST)) as reader:
        topics = {c.topic: c for c in reader.connections}
        for topic in (scan_topic, label_topic):
            if topic not in topics:
                raise ValueError(f"{path.name} has no topic {topic!r} (it has {', '.join(sorted(topics))})")
        conns = [topics[scan_topic], topics[label_topic]]
        pending, by_stamp = None, {}
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == label_topic:
                legs = np.array([(p.position.x, p.position.y) for p in msg.poses], dtype=np.float64)
                legs = legs.reshape(-1, 2)
                stamp = stamp_of(msg.header)
                if stamp != 0.0:
                    by_stamp[stamp] = legs
                elif pending is not None:
                    raise ValueError(
                        f"{path.name}: two unstamped label messages on {label_topic} before one scan: "
                        "the pairing (a label, then its scan) does not hold"
                    )
                else:
                    pending = legs
                continue
            frame = laser_scan_to_frame(msg)
            legs = by_stamp.pop(frame.stamp, pending)
            pending = None
            if legs is not None:
                out.append(LabelledScan(frame, legs))
    if by_stamp:
        raise ValueError(
            f"{path.name}: {len(by_stamp)} stamped label message(s) on {label_topic} match no scan's stamp"
        )
    return out
