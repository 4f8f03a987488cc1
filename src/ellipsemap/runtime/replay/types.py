"""What the readers hand to the replay loop: ``Recording`` (an opened file yielding
``ScanFrame``s), ``ReadCounts`` (what it saw) and ``ReplayError`` (a file that cannot be replayed).
``ScanFrame`` lives in ``ellipsemap.runtime.frames`` (the ROS glue builds them too) and is
re-exported here."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from ellipsemap.runtime.frames import ScanFrame
from ellipsemap.sensor import LidarGeometry

__all__ = ["ReadCounts", "Recording", "ReplayError", "ScanFrame"]


class ReplayError(Exception):
    """A recording that cannot be replayed: the message names the file and the problem, one line."""

    def __init__(self, path, problem: str):
        self.path = str(path)
        self.problem = " ".join(str(problem).split())  # one line, whatever the reader said
        super().__init__(f"{self.path}: {self.problem}")


@dataclass
class ReadCounts:
    """What a reader saw: frames read (good and bad), bad ones by reason with a first example."""

    frames_read: int = 0
    frames_good: int = 0
    bad: Counter = field(default_factory=Counter)
    bad_examples: dict = field(default_factory=dict)
    notes: Counter = field(default_factory=Counter)  # not errors: stamps synthesised, poses missing, ...

    def add_bad(self, reason: str, detail: str) -> None:
        self.bad[reason] += 1
        self.bad_examples.setdefault(reason, " ".join(str(detail).split())[:300])

    def first_problem(self) -> str:
        if not self.bad_examples:
            return ""
        reason, detail = next(iter(self.bad_examples.items()))
        return f"{reason}: {detail}"


class Recording:
    """A recording opened for replay. Subclasses fill in ``_frames``.

    ``frames(max_frames)`` yields the good ``ScanFrame``s; a bad frame (undecodable message,
    inconsistent LaserScan, malformed log line) is counted in ``counts`` and skipped. A file
    whose structure is broken, or that holds no usable scan at all, raises ``ReplayError``.
    """

    format: str = "?"

    def __init__(self, path):
        self.path = Path(path)
        self.counts = ReadCounts()
        self.topic: str = ""
        self.pose_source: str = "none"
        self.world_frame: str | None = None
        self.frame_id: str | None = None
        self.notices: list[str] = []

    def error(self, problem: str) -> ReplayError:
        return ReplayError(self.path, problem)

    def _frames(self):
        """Yield ``ScanFrame`` or ``(reason, detail)`` for a bad frame."""
        raise NotImplementedError

    def frames(self, max_frames: int | None = None):
        counts = self.counts
        it = self._frames()
        while max_frames is None or counts.frames_read < max_frames:
            try:
                item = next(it)
            except StopIteration:
                break
            except ReplayError:
                raise
            except Exception as err:  # the reader itself broke: the file is damaged
                raise self.error(
                    f"unreadable after {counts.frames_read} scans ({type(err).__name__}: {err})"
                ) from None
            counts.frames_read += 1
            if isinstance(item, ScanFrame):
                counts.frames_good += 1
                if self.frame_id is None:
                    self.frame_id = item.frame_id
                yield item
            else:
                counts.add_bad(*item)
        it.close()
        if counts.frames_good == 0:
            if counts.frames_read == 0:
                raise self.error(self.no_scans())
            raise self.error(f"none of the {counts.frames_read} scans is usable ({counts.first_problem()})")

    def no_scans(self) -> str:
        return f"no scans in {self.topic or 'the file'}"

    def first_frame(self) -> ScanFrame:
        """The first usable scan (reads the file from its start; ``counts`` are left alone)."""
        saved, self.counts = self.counts, ReadCounts()
        try:
            for frame in self.frames():
                return frame
        finally:
            self.counts = saved
        raise self.error("no usable scan")  # pragma: no cover (frames() raised already)

    def first_geometry(self) -> LidarGeometry:
        return self.first_frame().geometry

    def describe(self) -> dict:
        return {
            "file": str(self.path),
            "format": self.format,
            "topic": self.topic,
            "pose_source": self.pose_source,
            "world_frame": self.world_frame,
            "frame_id": self.frame_id,
        }

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
