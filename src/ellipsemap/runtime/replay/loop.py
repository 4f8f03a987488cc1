"""The replay loop: a recording through ``SituationAwareness``, scan by scan, the map written
over time, a summary at the end."""

from __future__ import annotations

import dataclasses
import math
import statistics
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console
from rich.table import Table

from ellipsemap.runtime.replay.bag import RosBag
from ellipsemap.runtime.replay.carmen import CarmenLog
from ellipsemap.runtime.replay.types import Recording, ReplayError
from ellipsemap.runtime.replay.writers import JsonlWriter, MarkerBagWriter

CARMEN_SUFFIXES = (".log", ".log.gz", ".clf", ".clf.gz", ".gfs", ".txt", ".txt.gz")
BAG_SUFFIXES = (".bag", ".db3", ".mcap")


def detect_format(path) -> str:
    """``ros`` (ROS 1 bag, ROS 2 bag directory) or ``carmen``; by name, else by the first bytes."""
    path = Path(path)
    if not path.exists():
        raise ReplayError(path, "no such file or directory")
    if path.is_dir():
        return "ros"
    name = path.name.lower()
    if name.endswith(BAG_SUFFIXES):
        return "ros"
    if name.endswith(CARMEN_SUFFIXES):
        return "carmen"
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as err:
        raise ReplayError(path, f"cannot open: {err.strerror or err}") from None
    if not head:
        raise ReplayError(path, "empty file")
    if head.startswith(b"#ROSBAG"):
        return "ros"
    if head.startswith(b"\x89MCAP") or head.startswith(b"SQLite format 3"):
        return "ros"
    return "carmen"


def open_recording(
    path,
    *,
    topic: str | None = None,
    pose: str | None = None,
    pose_topic: str | None = None,
    base_frame: str | None = None,
    world_frame: str | None = None,
    pose_max_age: float = 0.2,
    period: float = 1.0,
) -> Recording:
    """A ROS bag (``RosBag``) or a CARMEN log (``CarmenLog``), by the file; ``ReplayError`` if it
    cannot be opened or lacks what was asked for.

    ``pose``: ``None``/``auto`` (found from the file), ``none`` (static scanner), ``tf``, ``log``
    (CARMEN: the corrected pose), ``odom`` (CARMEN: raw odometry); ``pose_topic``: a pose topic.
    """
    path = Path(path)
    kind = detect_format(path)
    if kind == "carmen":
        if topic and topic not in ("FLASER", "ROBOTLASER1"):
            raise ReplayError(
                path, f"a CARMEN log has no topic {topic!r} (its scans are FLASER / ROBOTLASER1 lines)"
            )
        if pose_topic:
            raise ReplayError(
                path, f"a CARMEN log has no pose topic {pose_topic!r} (poses: log, odom or none)"
            )
        if pose == "tf":
            raise ReplayError(path, "a CARMEN log has no tf (poses: log, odom or none)")
        return CarmenLog(path, pose=pose or "log", period=period, world_frame=world_frame or "map")
    return RosBag(
        path,
        topic=topic,
        pose=pose or "auto",
        pose_topic=pose_topic,
        base_frame=base_frame,
        world_frame=world_frame,
        pose_max_age=pose_max_age,
    )


@dataclass
class Summary:
    """What a replay did. ``scans_read == scans_processed + sum(scans_skipped.values())``."""

    file: str
    format: str
    topic: str
    pose_source: str
    world_frame: str | None
    frame_id: str | None
    sensor: str | None
    scans_read: int = 0
    scans_processed: int = 0
    scans_skipped: dict = field(default_factory=dict)  # reason -> count (reader's and runtime's)
    skip_examples: dict = field(default_factory=dict)  # reason -> the first one's detail (reader)
    notes: dict = field(default_factory=dict)  # not skips: stamps synthesised, ...
    elements_created: int = 0
    elements_confirmed: int = 0
    elements_deleted: int = 0
    elements_final: int = 0
    confirmed_final: int = 0
    max_map_size: int = 0
    max_confirmed: int = 0
    mean_map_size: float = 0.0
    radii_median_confirmed: list | None = None  # [rx, ry] (m), each element's last estimate
    radii_median_all: list | None = None
    detections: int = 0
    ms_per_scan: float = 0.0  # SituationAwareness.process alone
    ms_per_scan_p95: float = 0.0
    ms_per_scan_total: float = 0.0  # reading, processing and writing
    wall_s: float = 0.0
    stopped: str = "end of recording"
    outputs: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)  # SituationAwareness.stats() of this replay
    notices: list = field(default_factory=list)

    @property
    def scans_skipped_total(self) -> int:
        return sum(self.scans_skipped.values())

    def consistent(self) -> bool:
        return self.scans_read == self.scans_processed + self.scans_skipped_total

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _median(values):
    return [round(statistics.median(v), 4) for v in zip(*values)] if values else None


def replay(
    recording,
    sa,
    *,
    out_jsonl=None,
    out_bag=None,
    bag_storage: str = "mcap",
    max_scans: int | None = None,
    show: bool = False,
    console=None,
    **open_kw,
) -> Summary:
    """Feed every scan of ``recording`` (a path, or an opened ``Recording``) to ``sa.process``
    with the scan's geometry and pose; write the map after each processed scan to ``out_jsonl``
    (JSON lines) and ``out_bag`` (a ROS 2 bag of MarkerArrays); stop after ``max_scans`` scans
    read. ``open_kw`` go to ``open_recording`` (``topic``, ``pose``, ``pose_topic``, ...).

    Raises ``ReplayError`` for a file that cannot be replayed (nothing is written then); a bad
    scan inside a good file is skipped and counted.
    """
    own = not isinstance(recording, Recording)
    rec = open_recording(recording, **open_kw) if own else recording
    writers = []
    try:
        if out_jsonl:
            writers.append(jsonl := JsonlWriter(out_jsonl))
        else:
            jsonl = None
        if out_bag:
            writers.append(bag := MarkerBagWriter(out_bag, storage=bag_storage))
        else:
            bag = None
        summary = _run(rec, sa, jsonl, bag, max_scans)
        for w in writers:
            summary.outputs["jsonl" if w is jsonl else "bag"] = str(w.commit())
        if bag is not None and bag.skipped:
            summary.notes["bag_scans_not_written"] = bag.skipped
    except BaseException:
        for w in writers:
            w.abort()
        raise
    finally:
        if own:
            rec.close()
    if show:
        print_summary(summary, console)
    return summary


def _run(rec: Recording, sa, jsonl, bag, max_scans) -> Summary:
    before = Counter(sa.stats())
    start = time.perf_counter()
    times, sizes = [], []
    confirmed_ids, radii = set(), {}
    max_size = max_confirmed = 0
    sensor = None
    for frame in rec.frames(max_scans):
        if sensor is None:
            sensor = frame.geometry.describe()
        t0 = time.perf_counter()
        ok = sa.process(frame.stamp, frame.ranges, robot_pose=frame.pose, geometry=frame.geometry)
        times.append(time.perf_counter() - t0)
        if not ok:
            continue
        elements = sa.map(frame.stamp)
        n_conf = 0
        for e in elements:
            radii[e.id] = (float(e.r[0]), float(e.r[1]), bool(e.confirmed))
            if e.confirmed:
                confirmed_ids.add(e.id)
                n_conf += 1
        sizes.append(len(elements))
        max_size, max_confirmed = max(max_size, len(elements)), max(max_confirmed, n_conf)
        world = rec.world_frame or frame.frame_id
        if jsonl is not None:
            jsonl.write(elements, frame.stamp)
        if bag is not None:
            bag.write(elements, frame.stamp, world, frame)
    wall = time.perf_counter() - start
    counts = rec.counts
    stats = {k: v for k, v in (Counter(sa.stats()) - before).items()}
    stats["elements"] = sa.stats().get("elements", 0)
    skipped = dict(counts.bad)
    for k, v in stats.items():
        if k.startswith("skipped_") and v:
            skipped[k[len("skipped_") :]] = skipped.get(k[len("skipped_") :], 0) + v
    final = sa.map()
    ms = sorted(t * 1e3 for t in times)
    info = rec.describe()
    return Summary(
        file=info["file"],
        format=info["format"],
        topic=info["topic"],
        pose_source=info["pose_source"],
        world_frame=info["world_frame"] or info["frame_id"],
        frame_id=info["frame_id"],
        sensor=sensor,
        scans_read=counts.frames_read,
        scans_processed=stats.get("scans_processed", 0),
        scans_skipped=skipped,
        skip_examples=dict(counts.bad_examples),
        notes=dict(counts.notes),
        elements_created=stats.get("map_initiated", 0),
        elements_confirmed=len(confirmed_ids),
        elements_deleted=stats.get("map_deleted", 0),
        elements_final=len(final),
        confirmed_final=sum(1 for e in final if e.confirmed),
        max_map_size=max_size,
        max_confirmed=max_confirmed,
        mean_map_size=round(sum(sizes) / len(sizes), 2) if sizes else 0.0,
        radii_median_confirmed=_median([(rx, ry) for rx, ry, c in radii.values() if c]),
        radii_median_all=_median([(rx, ry) for rx, ry, _ in radii.values()]),
        detections=stats.get("detections", 0),
        ms_per_scan=round(sum(ms) / len(ms), 3) if ms else 0.0,
        ms_per_scan_p95=round(ms[min(len(ms) - 1, math.ceil(0.95 * len(ms)) - 1)], 3) if ms else 0.0,
        ms_per_scan_total=round(wall * 1e3 / counts.frames_read, 3) if counts.frames_read else 0.0,
        wall_s=round(wall, 3),
        stopped="max_scans"
        if max_scans is not None and counts.frames_read >= max_scans
        else "end of recording",
        stats=stats,
        notices=list(rec.notices),
    )


def print_summary(summary: Summary, console=None) -> None:
    """The summary as a table (``rich``)."""
    console = console or Console()
    s = summary
    table = Table(title=f"replay of {s.file}", show_header=False, title_justify="left")
    table.add_column(style="bold")
    table.add_column()
    skipped = ", ".join(f"{k} {v}" for k, v in sorted(s.scans_skipped.items())) or "none"
    rows = [
        ("recording", f"{s.format}, {s.topic}, frame {s.frame_id}"),
        ("sensor", s.sensor or "?"),
        ("pose", s.pose_source),
        (
            "scans",
            f"{s.scans_read} read, {s.scans_processed} processed, {s.scans_skipped_total} skipped ({skipped})"
            + ("" if s.stopped == "end of recording" else "; stopped at --max-scans"),
        ),
        ("detections", str(s.detections)),
        (
            "elements",
            f"{s.elements_created} created, {s.elements_confirmed} confirmed, {s.elements_deleted} deleted; "
            f"{s.elements_final} at the end ({s.confirmed_final} confirmed)",
        ),
        ("map size", f"max {s.max_map_size} (confirmed {s.max_confirmed}), mean {s.mean_map_size}"),
        ("radii (median)", f"confirmed {s.radii_median_confirmed}, all {s.radii_median_all} m"),
        (
            "time",
            f"{s.ms_per_scan:.2f} ms per scan (p95 {s.ms_per_scan_p95:.2f}), "
            f"{s.ms_per_scan_total:.2f} ms with I/O, {s.wall_s:.1f} s in all",
        ),
    ]
    for reason, detail in s.skip_examples.items():
        rows.append((f"first {reason}", detail))
    for k, v in s.notes.items():
        rows.append(("note", f"{k}: {v}"))
    for n in s.notices:
        rows.append(("notice", n))
    for k, v in s.outputs.items():
        rows.append((f"wrote {k}", v))
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)
