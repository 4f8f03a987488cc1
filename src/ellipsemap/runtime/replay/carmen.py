"""CARMEN log files (``.log``, ``.clf``, gzipped or not): ``FLASER`` and ``ROBOTLASER1`` lines.

Old format (the Radish / Freiburg SLAM logs)::

    FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ipc_timestamp host logger_timestamp

``x y theta`` is the (here SLAM-corrected) pose of the laser in the world, ``odom_*`` the raw
odometry. The line carries no beam layout; CARMEN's own reader (``carmen_string_to_robot_
laser_message_orig`` with ``carmen_laser_guess_angle_increment``) takes the first beam at
-90 deg and, for a SICK LMS, an increment of 1 deg for 180/181 beams, 0.5 deg for 360/361,
0.25 deg for 400/401, else ``180 deg / (n - 1)``. So 180 beams run from -90 to +89 deg and 360
from -90 to +89.75 deg (the SICK's last beam is dropped). A range at or above ``no_return``
(80 m; the logs write ~81.9 m) is no return: NaN.

New format (``ROBOTLASER1``) states its layout: ``laser_type start_angle fov angular_resolution
maximum_range accuracy remission_mode n r_1..r_n n_rem rem_1..rem_k laser_x laser_y laser_theta
robot_x robot_y robot_theta tv rv forward_safety side_safety turn_axis ipc_timestamp host
logger_timestamp``.
"""

from __future__ import annotations

import gzip
import math
import zlib

import numpy as np

from ellipsemap.runtime.frames import ScanFrame
from ellipsemap.runtime.replay.types import Recording
from ellipsemap.sensor import LidarGeometry

NO_RETURN = 80.0  # m: CARMEN's maximum_range for a SICK LMS; ~81.9 in the logs = no return
LASER_LINES = ("FLASER", "ROBOTLASER1")
OTHER_LASERS = ("RLASER", "ROBOTLASER2", "RAWLASER1", "RAWLASER2", "LASER")
MAX_COUNT = 100_000  # readings or remissions in one line: more is a damaged count, not a laser


def carmen_geometry(n: int, range_max: float = NO_RETURN) -> LidarGeometry:
    """The beam layout CARMEN assumes for an old-format line of ``n`` beams (see the module doc)."""
    guesses = {180: 1.0, 181: 1.0, 360: 0.5, 361: 0.5, 400: 0.25, 401: 0.25}
    inc = math.radians(guesses[n]) if n in guesses else (math.pi / (n - 1) if n > 1 else math.radians(1.0))
    return LidarGeometry(
        angle_min=-math.pi / 2, angle_increment=inc, n_beams=int(n), range_min=0.0, range_max=float(range_max)
    )


def _count(tok: list[str], i: int, what: str, low: int) -> int:
    """The count at ``tok[i]``: plain digits only (``int`` would also take ``+5`` or ``1_80``)."""
    if i >= len(tok):
        raise ValueError(f"{len(tok)} fields: the line ends before its {what} count (field {i + 1})")
    text = tok[i]
    n = int(text) if text.isascii() and text.isdigit() else None
    if n is None or not low <= n <= MAX_COUNT:
        raise ValueError(f"{what} count {text!r}: must be a whole number from {low} to {MAX_COUNT}")
    return n


def _fields(tok: list[str], need: int, kind: str, what: str) -> None:
    """A line with ``what`` has ``need`` fields through ipc_timestamp, plus host and logger_timestamp."""
    if not need <= len(tok) <= need + 2:
        raise ValueError(f"{len(tok)} fields: {kind} with {what} has {need} to {need + 2}")


def _opener(path):
    with open(path, "rb") as f:
        magic = f.read(2)
    if magic == b"\x1f\x8b":
        return lambda: gzip.open(path, "rt", encoding="latin-1", newline="")
    return lambda: open(path, "rt", encoding="latin-1", newline="")


class CarmenLog(Recording):
    """A CARMEN log. ``pose``: ``log`` (the corrected laser pose, default), ``odom`` (the raw
    odometry in the same line), or ``none`` (identity: a static scanner).

    Missing timestamps (both 0, as in the Freiburg campus log) are synthesised: the previous
    scan's stamp plus ``period`` seconds (counted in ``counts.notes['stamps_synthesised']``).
    """

    format = "carmen"

    def __init__(
        self,
        path,
        pose: str = "log",
        period: float = 1.0,
        no_return: float = NO_RETURN,
        frame_id: str = "laser",
        world_frame: str = "map",
    ):
        super().__init__(path)
        if pose in (None, "auto"):
            pose = "log"
        if pose not in ("log", "odom", "none"):
            raise self.error(f"pose source {pose!r} does not exist in a CARMEN log (log, odom or none)")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period={period!r} must be a finite number of seconds > 0")
        self.pose_mode, self.period, self.no_return = pose, float(period), float(no_return)
        self.topic = "FLASER"
        self.pose_source = {
            "log": "log (corrected x y theta)",
            "odom": "log (raw odometry)",
            "none": "none (static scanner: identity pose)",
        }[pose]
        self.world_frame = world_frame if pose != "none" else frame_id
        self._frame = frame_id
        self._geometries: dict = {}
        try:
            size = self.path.stat().st_size
        except OSError as err:
            raise self.error(f"cannot open: {err.strerror or err}") from None
        if self.path.is_dir():
            raise self.error("is a directory, not a CARMEN log")
        if size == 0:
            raise self.error("empty file")
        self._open = _opener(self.path)

    def no_scans(self) -> str:
        return "no FLASER or ROBOTLASER1 line: not a CARMEN log?"

    def _geometry(self, n: int) -> LidarGeometry:
        g = self._geometries.get(n)
        if g is None:
            g = self._geometries[n] = carmen_geometry(n, self.no_return)
        return g

    def _frames(self):
        last = None
        try:
            f = self._open()
        except OSError as err:
            raise self.error(f"cannot open: {err}") from None
        try:
            lineno = 0
            while True:
                try:
                    line = f.readline()
                except (EOFError, OSError, zlib.error) as err:  # a damaged or cut gzip stream
                    raise self.error(
                        f"corrupt or truncated gzip data after line {lineno} ({type(err).__name__}: {err})"
                    ) from None
                if not line:
                    break
                lineno += 1
                head = line[:12].split(maxsplit=1)
                if not head or head[0] not in LASER_LINES:
                    if head and head[0] in OTHER_LASERS:
                        self.counts.notes[f"{head[0]}_lines_ignored"] += 1
                    continue
                try:
                    frame = self._parse(line.split(), last)
                except (ValueError, IndexError, OverflowError) as err:
                    cut = "" if line.endswith("\n") else " (the file ends inside this line: truncated?)"
                    yield ("bad_line", f"line {lineno}: {err}{cut}")
                    continue
                last = frame.stamp
                yield frame
        finally:
            f.close()

    def _parse(self, tok: list[str], last: float | None) -> ScanFrame:
        # The counts place every later field, so each is checked against the line's length: a
        # wrong one would otherwise read the pose and the stamp from the ranges or the remissions.
        if tok[0] == "FLASER":
            n = _count(tok, 1, "reading", 1)
            need = 2 + n + 7  # through ipc_timestamp; host and logger_timestamp may be missing
            _fields(tok, need, "FLASER", f"{n} readings")
            ranges = np.array(tok[2 : 2 + n], dtype=np.float64)
            rest = [float(x) for x in tok[2 + n : 2 + n + 7]]
            pose, odom, stamps = rest[0:3], rest[3:6], [rest[6]]
            if len(tok) >= need + 2:
                stamps.append(float(tok[need + 1]))
            geometry = self._geometry(n)
        else:  # ROBOTLASER1
            n = _count(tok, 8, "reading", 1)
            n_rem = _count(tok, 9 + n, "remission", 0)
            _, start, fov, res, max_range, _, _ = (float(x) for x in tok[1:8])
            ranges = np.array(tok[9 : 9 + n], dtype=np.float64)
            k = 9 + n + 1 + n_rem
            _fields(tok, k + 12, "ROBOTLASER1", f"{n} readings and {n_rem} remissions")
            np.array(tok[10 + n : k], dtype=np.float64)  # unused, but a non-number there: a damaged line
            rest = [float(x) for x in tok[k : k + 12]]
            pose, odom, stamps = rest[0:3], rest[3:6], [rest[11]]
            if len(tok) >= k + 14:
                stamps.append(float(tok[k + 13]))
            limit = min(max_range, self.no_return) if max_range > 0 else self.no_return
            geometry = LidarGeometry(
                angle_min=start, angle_increment=res, n_beams=n, range_min=0.0, range_max=limit
            )
            del fov
        with np.errstate(invalid="ignore"):
            ranges[ranges >= geometry.range_max] = np.nan
        stamp = next((s for s in stamps if math.isfinite(s) and s > 0), None)
        if stamp is None:
            self.counts.notes["stamps_synthesised"] += 1
            stamp = 0.0 if last is None else last + self.period
        robot = {"log": tuple(pose), "odom": tuple(odom), "none": (0.0, 0.0, 0.0)}[self.pose_mode]
        return ScanFrame(stamp=stamp, ranges=ranges, geometry=geometry, pose=robot, frame_id=self._frame)
