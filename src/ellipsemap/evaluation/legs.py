"""Leg recall on labelled real scans, per detector, through the runtime's own path.

A labelled leg is *found* in a scan when a detection of that scan, matched one to one (the
assignment of least total distance), has its centre within ``max_offset`` of the label and a
major radius within ``[radius_min, radius_max]`` (leg-sized). A label lies on the leg's visible
surface, so a true centre lies about one radius behind it: ``depth`` is the detection's range
minus the label's, positive when the centre is behind the mark, as it should be.

Over a recording, the labels are linked into legs (a leg moves less than ``track_gate`` between
scans) and the map is run on every scan: a leg's *ids* are the distinct confirmed map elements
that found it over its life (one is ideal; zero: the map never confirmed it).

Each missed label gets one cause, the first that holds: ``unseen`` (no return of the scan within
``max_offset`` of it), ``no_detection`` (no detection that near), ``not_leg_sized`` (only detections
of another size that near), ``taken`` (the leg-sized one near it went to another label). A label
farther than ``label_surface`` from every return is not on a leg's surface, as labels should be:
such labels are counted, among all and among the missed.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.optimize import linear_sum_assignment

from ellipsemap.evaluation.labelled import LabelledScan

MISS_CAUSES = ("unseen", "no_detection", "not_leg_sized", "taken")


@dataclass(frozen=True)
class LegCriteria:
    max_offset: float  # m: centre to label
    radius_min: float  # m: the major radius of a leg-sized ellipse
    radius_max: float
    label_surface: float = 0.03  # m: a label farther than this from every return is off the leg's surface

    @classmethod
    def from_config(cls, cfg) -> "LegCriteria":
        return cls(
            float(cfg["max_offset"]),
            float(cfg["radius_min"]),
            float(cfg["radius_max"]),
            float(cfg["label_surface"]),
        )

    def leg_sized(self, ellipses: np.ndarray) -> np.ndarray:
        major = np.maximum(ellipses[:, 3], ellipses[:, 4])
        return (major >= self.radius_min) & (major <= self.radius_max)


def match(legs: np.ndarray, ellipses: np.ndarray, criteria: LegCriteria) -> np.ndarray:
    """For each label, the index of the detection that finds it, or -1."""
    out = np.full(len(legs), -1, dtype=np.int64)
    if len(legs) == 0 or len(ellipses) == 0:
        return out
    d = np.linalg.norm(legs[:, None, :] - ellipses[None, :, :2], axis=2)
    ok = criteria.leg_sized(ellipses)[None, :] & (d <= criteria.max_offset)
    cost = np.where(ok, d, 1e6)  # the gate as a cost no real pairing reaches
    rows, cols = linear_sum_assignment(cost)
    keep = ok[rows, cols]
    out[rows[keep]] = cols[keep]
    return out


def miss_causes(
    legs: np.ndarray, ellipses: np.ndarray, found: np.ndarray, points: np.ndarray, criteria
) -> list:
    """The cause of each missed label (``found < 0``), as in the module docstring, in label order."""
    near = np.linalg.norm(legs[:, None, :] - ellipses[None, :, :2], axis=2) <= criteria.max_offset
    sized = criteria.leg_sized(ellipses)
    out = []
    for i in np.flatnonzero(found < 0):
        gap = np.linalg.norm(points - legs[i], axis=1)
        if not (gap <= criteria.max_offset).any():
            out.append("unseen")
        elif not near[i].any():
            out.append("no_detection")
        elif not (near[i] & sized).any():
            out.append("not_leg_sized")
        else:
            out.append("taken")
    return out


def off_surface(legs: np.ndarray, points: np.ndarray, criteria) -> np.ndarray:
    """Per label: no return within ``label_surface`` of it."""
    if len(legs) == 0 or len(points) == 0:
        return np.ones(len(legs), bool)
    return np.linalg.norm(legs[:, None, :] - points[None], axis=2).min(axis=1) > criteria.label_surface


def link_legs(scans: list[LabelledScan], gate: float, max_gap: float) -> list[np.ndarray]:
    """A leg number for each label of each scan: a label within ``gate`` (m) of a leg last
    labelled at most ``max_gap`` (s) before is that leg (one to one, least total distance), so a
    leg left unlabelled for a scan or two keeps its number; any other label starts a leg."""
    out, next_id = [], 0
    where: dict[int, tuple[np.ndarray, float]] = {}  # leg -> (last mark, its stamp)
    for scan in scans:
        t = scan.frame.stamp
        live = [k for k, (_, last) in where.items() if t - last <= max_gap]
        ids = np.full(len(scan.legs), -1, dtype=np.int64)
        if live and len(ids):
            prev = np.array([where[k][0] for k in live])
            d = np.linalg.norm(scan.legs[:, None] - prev[None], axis=2)
            rows, cols = linear_sum_assignment(np.where(d <= gate, d, 1e6))
            keep = d[rows, cols] <= gate
            ids[rows[keep]] = np.array(live)[cols[keep]]
        for i in np.flatnonzero(ids < 0):
            ids[i], next_id = next_id, next_id + 1
        for leg, k in zip(scan.legs, ids):
            where[int(k)] = (leg, t)
        out.append(ids)
    return out


@dataclass
class LegScore:
    """One detector on one recording."""

    labels: int = 0
    found: int = 0
    offsets: list = field(default_factory=list)  # m, centre to label, found legs
    depths: list = field(default_factory=list)  # m, detection range minus label range
    radii: list = field(default_factory=list)  # (major, minor) of found legs
    detections: int = 0
    leg_sized: int = 0
    seconds: float = 0.0
    scans: int = 0
    ids_per_leg: list = field(default_factory=list)  # distinct confirmed ids that found each leg
    leg_scans: list = field(default_factory=list)  # scans each leg was labelled in
    skipped: dict = field(default_factory=dict)  # the map run's skipped scans, by reason
    misses: dict = field(default_factory=dict)  # missed labels by cause (MISS_CAUSES)
    labels_off: int = 0  # labels off every return (label_surface)
    misses_off: int = 0  # of them, the missed

    def add(self, other: "LegScore") -> None:
        """Pool ``other`` (another recording) into this score."""
        for f in fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            if isinstance(mine, list):
                mine.extend(theirs)
            elif isinstance(mine, dict):
                setattr(self, f.name, dict(Counter(mine) + Counter(theirs)))
            else:
                setattr(self, f.name, mine + theirs)

    @property
    def recall(self) -> float:
        return self.found / self.labels if self.labels else float("nan")

    def summary(self, min_leg_scans: int) -> dict:
        radii = np.array(self.radii).reshape(-1, 2)
        offsets, depths = np.array(self.offsets), np.array(self.depths)
        long = [n for n, s in zip(self.ids_per_leg, self.leg_scans) if s >= min_leg_scans]

        def q(a, p):
            return float(np.percentile(a, p)) if len(a) else float("nan")

        return {
            "scans": self.scans,
            "labels": self.labels,
            "found": self.found,
            "recall": self.recall,
            "offset_median": q(offsets, 50),
            "offset_p90": q(offsets, 90),
            "depth_median": q(depths, 50),
            "major_median": q(radii[:, 0], 50),
            "minor_median": q(radii[:, 1], 50),
            "detections_per_scan": self.detections / max(self.scans, 1),
            "leg_sized_per_scan": self.leg_sized / max(self.scans, 1),
            "scans_per_s": self.scans / self.seconds if self.seconds > 0 else float("nan"),
            "legs": len(long),
            "ids_per_leg_mean": float(np.mean(long)) if long else float("nan"),
            "legs_one_id": float(np.mean([n == 1 for n in long])) if long else float("nan"),
            "legs_no_id": float(np.mean([n == 0 for n in long])) if long else float("nan"),
            "skipped": dict(self.skipped),
            "misses": {k: int(self.misses.get(k, 0)) for k in MISS_CAUSES},
            "labels_off_surface": self.labels_off,
            "misses_off_surface": self.misses_off,
        }


def score(sa, scans: list[LabelledScan], criteria: LegCriteria, leg_ids: list[np.ndarray]) -> LegScore:
    """One pass of the runtime over a recording (a still scanner: the identity pose): each scan's
    detections against its labels (recall, offsets, radii), and the map's confirmed elements against
    the labelled legs (distinct ids per leg). scans/s is the whole step, map included. A scan the
    scan clock holds (the first scans after a gap in the recording) is scored once the map takes
    it, with what the detector found in it then."""
    s = LegScore()
    found_in: dict[float, np.ndarray] = {}
    sa.on_detections = lambda stamp, z: found_in.__setitem__(stamp, np.asarray(z, np.float64))
    ids: dict[int, set] = {}
    seen: dict[int, int] = {}
    waiting: list = []
    for scan, legs in zip(scans, leg_ids):
        t = time.perf_counter()
        sa.process(
            scan.frame.stamp, scan.frame.ranges, robot_pose=(0.0, 0.0, 0.0), geometry=scan.frame.geometry
        )
        s.seconds += time.perf_counter() - t
        waiting.append((scan, legs))
        held = set(sa.clock.held_stamps)
        ready = [w for w in waiting if w[0].frame.stamp not in held]
        waiting = [w for w in waiting if w[0].frame.stamp in held]
        for scan_, legs_ in ready:
            _score_scan(
                s, sa, scan_, legs_, found_in.pop(scan_.frame.stamp, np.zeros((0, 5))), criteria, ids, seen
            )
    for scan_, legs_ in waiting:  # held to the end: never taken
        _score_scan(s, sa, scan_, legs_, np.zeros((0, 5)), criteria, ids, seen)
    sa.on_detections = None
    s.ids_per_leg = [len(ids[k]) for k in sorted(ids)]
    s.leg_scans = [seen[k] for k in sorted(ids)]
    s.skipped = {k: v for k, v in sa.stats().items() if k.startswith("skipped_")}
    return s


def _score_scan(s: LegScore, sa, scan: LabelledScan, legs, z, criteria: LegCriteria, ids, seen) -> None:
    """One scan's detections ``z`` (what the map was given) against its labels, and the map's
    confirmed elements now against its labelled legs."""
    s.scans += 1
    s.detections += len(z)
    s.leg_sized += int(criteria.leg_sized(z).sum())
    s.labels += len(scan.legs)
    found = match(scan.legs, z, criteria)
    g = scan.frame.geometry
    points = g.to_points(np.where(scan.frame.ranges >= g.range_min, scan.frame.ranges, np.nan))
    points = points[np.isfinite(points).all(axis=1)]
    off = off_surface(scan.legs, points, criteria)
    s.labels_off += int(off.sum())
    s.misses_off += int((off & (found < 0)).sum())
    s.misses = dict(Counter(s.misses) + Counter(miss_causes(scan.legs, z, found, points, criteria)))
    for leg, j in zip(scan.legs, found):
        if j < 0:
            continue
        s.found += 1
        s.offsets.append(float(np.linalg.norm(z[j, :2] - leg)))
        s.depths.append(float(np.linalg.norm(z[j, :2]) - np.linalg.norm(leg)))
        s.radii.append((float(max(z[j, 3:5])), float(min(z[j, 3:5]))))
    elements = sa.map(confirmed_only=True)
    m = np.array([[*e.t[:2], e.psi, *e.r] for e in elements]).reshape(-1, 5)
    for leg, j in zip(legs, match(scan.legs, m, criteria)):
        seen[int(leg)] = seen.get(int(leg), 0) + 1
        ids.setdefault(int(leg), set())
        if j >= 0:
            ids[int(leg)].add(elements[j].id)
