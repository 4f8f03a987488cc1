"""SituationAwareness: scans and robot poses in, a map of ellipses out (docs/paper.md Fig. 3).

front end (range limiter, horizontal projection, segmentation) -> detector (one ellipse per
segment) -> semantic map (error-state EKF per element). Bad input never stops it: a scan that
cannot be used is counted by reason (``stats()``), logged, and leaves the map as it was.
"""

from __future__ import annotations

import bisect
import dataclasses
import logging
import math
import threading
from collections import Counter, OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ellipsemap.baselines import build_detector
from ellipsemap.geometry import rot3, wrap_angle
from ellipsemap.grouping import GroupingConfig
from ellipsemap.mapping import MappingConfig, SemanticMap
from ellipsemap.mapping.frames import Calibration
from ellipsemap.mapping.lifecycle import OcclusionTest
from ellipsemap.perception import FrontEnd, FrontEndConfig
from ellipsemap.runtime.clock import CONFIRMED, DUPLICATE, HELD, STALE, ScanClock
from ellipsemap.runtime.config import (
    DetectorConfig,
    InputConfig,
    apply_overrides,
    default_runtime_dir,
    load_runtime_config,
)
from ellipsemap.runtime.detector import Detector, card_path_for, read_card
from ellipsemap.runtime.inputs import InputError, as_pose6, as_ranges, as_stamp, valid_beams
from ellipsemap.runtime.one_pass import OnePassDetector, is_one_pass
from ellipsemap.runtime.resample import Resampler
from ellipsemap.sensor import LidarGeometry

log = logging.getLogger("ellipsemap.runtime")

# conf/runtime/detector.yaml's keys: every one is needed (no default in the code), each may be overridden
DETECTOR_KEYS = {f.name for f in dataclasses.fields(DetectorConfig)}
INPUT_KEYS = {f.name for f in dataclasses.fields(InputConfig)}


@dataclass(frozen=True)
class MapElement:
    """One mapped object, in world coordinates, with its covariances."""

    id: int
    t: np.ndarray  # (2,) centre (m)
    v: np.ndarray  # (2,) velocity (m/s)
    psi: float  # orientation of the rx axis (rad, [-pi/2, pi/2))
    w: float  # turn rate (rad/s)
    r: np.ndarray  # (2,) radii, rx >= ry (m)
    confirmed: bool
    cov_t: np.ndarray  # (2, 2)
    cov_v: np.ndarray  # (2, 2)
    var_psi: float
    var_w: float
    cov_r: np.ndarray  # (2, 2)
    last_update: float  # stamp of its last detection (s)

    @property
    def status(self) -> str:
        return "confirmed" if self.confirmed else "tentative"

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()} | {
            "status": self.status
        }


class PoseBuffer:
    """Recent robot poses, interpolated to a scan's stamp (linear, yaw on the circle)."""

    def __init__(self, max_age: float, size: int = 200, max_backward_jump: float = math.inf):
        self.max_age, self.size, self.max_backward_jump = max_age, size, max_backward_jump
        self.stamps: list[float] = []
        self.poses: list[np.ndarray] = []

    def add(self, stamp: float, pose: np.ndarray) -> None:
        if self.stamps and stamp < self.stamps[-1] - self.max_backward_jump:
            self.clear()  # the pose clock went back (a looped bag): the old time line is not this one
        i = bisect.bisect(self.stamps, stamp)
        self.stamps.insert(i, stamp)
        self.poses.insert(i, pose)
        if len(self.stamps) > self.size:
            del self.stamps[0], self.poses[0]

    def clear(self) -> None:
        self.stamps.clear()
        self.poses.clear()

    def at(self, stamp: float):
        """The pose at ``stamp``: interpolated between neighbours less than ``2 max_age`` apart,
        else the nearest one within ``max_age``, else None."""
        n = len(self.stamps)
        if n == 0:
            return None
        i = bisect.bisect_left(self.stamps, stamp)
        if 0 < i < n and self.stamps[i] - self.stamps[i - 1] <= 2 * self.max_age:
            t0, t1 = self.stamps[i - 1], self.stamps[i]
            a = (stamp - t0) / (t1 - t0) if t1 > t0 else 0.0
            p0, p1 = self.poses[i - 1], self.poses[i]
            p = p0 + a * (p1 - p0)
            p[3:] = p0[3:] + a * wrap_angle(p1[3:] - p0[3:])
            return p
        j = min((k for k in (i - 1, i) if 0 <= k < n), key=lambda k: abs(self.stamps[k] - stamp))
        return self.poses[j].copy() if abs(self.stamps[j] - stamp) <= self.max_age else None


NOISE_KEYS = ("detection_sigma", "detection_sigma_range", "detection_frame")  # one measurement model


def card_noise(card: dict, polar: bool = False) -> dict:
    """The mapping settings of the detection noise R (eqs. 13-15) measured for this model at export
    (its card), not a guess: one sd per output in the sensor frame (``detection_sigma``), or with
    ``polar`` the card's table per range, along and across the line of sight
    (``detection_sigma_polar``) where it has one; {} for neither."""
    table = card.get("detection_sigma_polar") if polar else None
    if table and table.get("sigma"):
        return {
            "detection_sigma": [[float(v) for v in row] for row in table["sigma"]],
            "detection_sigma_range": [float(r) for r in table["range"]],
            "detection_frame": "polar",
        }
    if polar:
        log.warning(
            "detector.noise=card_polar: the model card has no detection_sigma_polar table "
            "(exported before it, or too few test scans); using its sensor-frame detection_sigma"
        )
    if card.get("detection_sigma"):
        return {
            "detection_sigma": [float(s) for s in card["detection_sigma"]],
            "detection_sigma_range": [],
            "detection_frame": "sensor",
        }
    return {}


def usable(z: np.ndarray) -> np.ndarray:
    """Which detections ``(K, 5)`` the map may take: finite, both radii positive."""
    return np.all(np.isfinite(z), axis=1) & (z[:, 3] > 0) & (z[:, 4] > 0)


class SituationAwareness:
    """The runtime. Thread-safe: ``process``, ``add_pose``, ``detect``, ``map`` and ``stats`` take
    one lock, so callbacks of a multi-threaded executor may call them concurrently (they run one
    at a time)."""

    def __init__(self, detector, geometry: LidarGeometry, config: dict):
        self.detector, self.geometry = detector, geometry
        self.config = config
        self.input = inp = InputConfig.from_dict(config.get("input"))
        cal = inp.calibration
        self.calib_rotation = rot3(
            *(math.radians(float(cal.get(k, 0.0))) for k in ("roll_deg", "pitch_deg", "yaw_deg"))
        )
        self.calib_translation = np.array([float(cal.get(k, 0.0)) for k in ("x", "y", "z")])
        self.front_end = FrontEnd(
            geometry,
            FrontEndConfig.from_dict(config.get("perception")),
            self.calib_rotation,
            self.calib_translation,
        )
        self.map_config = MappingConfig.from_dict(config.get("mapping"))
        self.semantic_map = SemanticMap(self.map_config)
        self.clock = ScanClock(
            inp.clock_max_forward_jump,
            inp.clock_max_backward_jump,
            inp.clock_max_step,
            inp.clock_backward,
            inp.clock_confirm_scans,
            inp.clock_step_periods,
            inp.clock_period_steps,
            inp.clock_candidate_lines,
        )
        self.poses = PoseBuffer(inp.pose_max_age, max_backward_jump=inp.clock_max_backward_jump)
        self._resamplers: OrderedDict = OrderedDict()  # LidarGeometry -> Resampler, least recent first
        self._stats: Counter = Counter()
        self._logged: Counter = Counter()
        self._lock = threading.RLock()
        # called with (stamp, detections (K, 5) in the sensor frame) for every scan the map takes,
        # when it takes it: a held scan's once its time line is confirmed (an evaluation's hook)
        self.on_detections = None

    # --- construction --------------------------------------------------------------------------
    @staticmethod
    def _config(config_dir, overrides) -> dict:
        known = {
            "perception": {f.name for f in dataclasses.fields(FrontEndConfig)},
            "mapping": {f.name for f in dataclasses.fields(MappingConfig)},
            "detector": DETECTOR_KEYS,
            "input": INPUT_KEYS,
            "grouping": {f.name for f in dataclasses.fields(GroupingConfig)},
        }
        return apply_overrides(load_runtime_config(config_dir), overrides, known)

    @classmethod
    def from_model(cls, onnx_path, config_dir=None, **overrides) -> "SituationAwareness":
        """The default runtime config (``conf/runtime/``) with the exported model at ``onnx_path``.

        Overrides are keyword arguments naming a setting of any section (``min_hits=4``,
        ``gate_probability=0.99``, ``threads=1``), or ``section__key`` to be explicit.
        """
        config = cls._config(config_dir, overrides)
        d = config["detector"]
        missing = sorted(DETECTOR_KEYS - set(d))
        if missing:
            where = Path(config_dir) if config_dir else default_runtime_dir()
            raise ValueError(
                f"{', '.join('detector.' + k for k in missing)} missing: the key(s) belong in "
                f"{where / 'detector.yaml'} (conf/runtime/detector.yaml has them all; the code "
                "holds no default for them)"
            )
        d = DetectorConfig(**{k: d[k] for k in DETECTOR_KEYS})
        loading = dict(
            threads=d.threads or None,
            providers=list(d.providers),
            optimization=d.optimization,
            min_radius=d.min_radius,
            log_severity=d.log_severity,
        )
        card_path = card_path_for(onnx_path)
        card = read_card(card_path) if card_path.exists() else None
        if card is not None and is_one_pass(card):  # one call per scan, no segmentation
            detector = OnePassDetector.from_onnx(onnx_path, card, grouping=config.get("grouping"), **loading)
        else:
            detector = Detector.from_onnx(onnx_path, card, max_batch=d.max_batch, **loading)
        noise = d.noise
        # R from the card unless the caller sets the noise model itself (sd, ranges or frame)
        own = any(k.split("__")[-1] in NOISE_KEYS for k in overrides)
        if noise in ("card", "card_polar") and not own:
            config["mapping"] = {
                **config.get("mapping", {}),
                **card_noise(detector.card, polar=noise == "card_polar"),
            }
        return cls(detector, detector.geometry, config)

    @classmethod
    def with_classical(
        cls,
        name: str = "sensor_aware",
        geometry: LidarGeometry | None = None,
        config_dir=None,
        detector_config: dict | None = None,
        **overrides,
    ) -> "SituationAwareness":
        """A classical fit stands in for the CNN (no model needed)."""
        geometry = geometry or LidarGeometry()
        fit = build_detector(name, **(detector_config or {}))

        class Classical:
            def __init__(self):
                self.geometry = geometry

            def detect(self, segments):
                return fit.fit_batch(segments, geometry)

        return cls(Classical(), geometry, cls._config(config_dir, overrides))

    # --- input ---------------------------------------------------------------------------------
    def _skip(self, reason: str, detail: str = "", count: int = 1) -> bool:
        self._stats[f"skipped_{reason}"] += count
        self._logged[reason] += 1
        n = self._logged[reason]
        if n <= 3 or n % 1000 == 0:
            log.warning("scan skipped (%s, %d so far)%s", reason, n, f": {detail}" if detail else "")
        return False

    def add_pose(self, stamp, robot_pose) -> bool:
        """Buffer a pose for scans that come without one (asynchronous localisation)."""
        with self._lock:
            try:
                stamp = as_stamp(stamp, self.input.max_abs_stamp)
                pose = as_pose6(robot_pose, self.input.max_abs_position)
            except InputError:
                self._stats["poses_rejected"] += 1
                return False
            self.poses.add(stamp, pose)
            return True

    def _resampler(self, geometry: LidarGeometry) -> Resampler:
        """The resampling from ``geometry`` onto the model's beams, kept for the last
        ``input.resampler_cache`` geometries; one within ``same_as``'s tolerance of a kept one
        (a driver's angle_min jittering in its last bits) shares it."""
        for known in self._resamplers:
            if known.same_as(geometry):
                self._resamplers.move_to_end(known)
                return self._resamplers[known]
        resampler = self._resamplers[geometry] = Resampler(geometry, self.geometry)
        while len(self._resamplers) > self.input.resampler_cache:
            self._resamplers.popitem(last=False)
        return resampler

    def _scan(self, ranges, geometry) -> np.ndarray:
        """The scan on the model's beams, or :class:`InputError` (``bad_scan``, ``no_valid_beams``)."""
        r = as_ranges(ranges)
        foreign = geometry is not None and not geometry.same_as(self.geometry)
        if foreign and self.input.geometry_mismatch == "refuse":
            raise InputError(
                "bad_scan",
                f"the scan comes from {geometry.describe()}, the model expects "
                f"{self.geometry.describe()} (input.geometry_mismatch=refuse)",
            )
        source = geometry if foreign else self.geometry
        if r.size != source.n_beams:
            raise InputError(
                "bad_scan",
                f"{r.size} ranges for {source.describe()}" + ("" if foreign else ", the model's sensor"),
            )
        valid = valid_beams(r, self.input.max_valid_range)  # judged on the scan as it came
        with np.errstate(invalid="ignore"):
            sees = np.isnan(r) | (r >= self.front_end.cfg.range_min)  # a miss, or a return in the window
            if not self.front_end.cfg.near_breaks:
                sees |= r <= 0  # such a driver's "no return"
        if foreign:
            r = self._resampler(geometry)(r)
        if not valid.any():
            # misses (NaN, +inf) say "nothing there"; zeros, negatives, absurd values say nothing
            raise InputError(
                "no_valid_beams",
                "no beam holds a return or a miss (all zero, negative, -inf or "
                f"above input.max_valid_range={self.input.max_valid_range:g} m): "
                "the sensor is failing; the map is left as it was",
            )
        if not sees.any():
            raise InputError(
                "sensor_covered",
                f"every beam reads nearer than perception.range_min={self.front_end.cfg.range_min:g} m: "
                "the sensor is covered or dirty; the map is left as it was",
            )
        with np.errstate(invalid="ignore"):
            self._stats["beams_nan"] += int(np.isnan(r).sum())
            self._stats["beams_inf"] += int((r == np.inf).sum())  # -inf: with the non-positive
            self._stats["beams_nonpositive"] += int((r <= 0).sum())
        return r

    def process(self, stamp, ranges, robot_pose=None, geometry: LidarGeometry | None = None) -> bool:
        """Ingest one scan; True when it updated the map. Never raises on bad input: a scan that
        cannot be used is counted in ``stats()`` as ``skipped_<reason>`` and leaves the map as it
        was (``bad_stamp``, ``stale_stamp``, ``duplicate_stamp``, ``clock_glitch``, ``bad_pose``,
        ``bad_scan``, ``no_valid_beams``, ``sensor_covered``, ``internal_error``). A scan of misses
        alone is a view of nothing and is processed; a scan with no valid beam, or every beam
        nearer than ``range_min``, is a sensor fault and is skipped. A scan off the clock's time
        line is held (False) and processed once its line is confirmed (docs/design.md).
        """
        with self._lock:
            try:
                return self._process(stamp, ranges, robot_pose, geometry)
            except InputError as err:
                return self._skip(err.reason, str(err))
            except Exception as err:  # the runtime must not stop: count, log, go on
                log.exception("scan at %r not processed", stamp)
                return self._skip("internal_error", f"{type(err).__name__}: {err}")

    def _process(self, stamp, ranges, robot_pose, geometry) -> bool:
        # the scan is judged whole before the clock sees it: a scan that is then skipped must
        # not count towards confirming a new time line
        stamp = as_stamp(stamp, self.input.max_abs_stamp)
        pose = (
            as_pose6(robot_pose, self.input.max_abs_position)
            if robot_pose is not None
            else self.poses.at(stamp)
        )
        if pose is None:
            return self._skip(
                "bad_pose", f"no pose given and none buffered within {self.input.pose_max_age:g} s of {stamp}"
            )
        r = self._scan(ranges, geometry)
        last = self.clock.last
        verdict, confirmation = self.clock.judge(stamp, (r, pose))
        self._count_glitches()
        if verdict == DUPLICATE:
            return self._skip("duplicate_stamp", str(stamp))
        if verdict == STALE:
            return self._skip("stale_stamp", f"{stamp} < last {last}")
        if verdict == HELD:
            self._logged["clock_held"] += 1
            if self._logged["clock_held"] <= 3:
                log.warning(
                    "scan at %s s held: it is off the scan clock's time line (last %s s); its "
                    "scans are processed once input.clock_confirm_scans=%d agree (a real jump), "
                    "else dropped as a clock_glitch",
                    stamp,
                    last,
                    self.input.clock_confirm_scans,
                )
            return False
        if verdict == CONFIRMED:
            if confirmation.restart:
                self._restart_map(last, confirmation.held[0][0])
            else:
                self._stats["clock_gaps"] += 1
            ok = [self._replay(t, *payload) for t, payload in confirmation.held]
            return ok[[t for t, _ in confirmation.held].index(stamp)]
        self._step(stamp, r, pose)
        return True

    def _replay(self, stamp, r, pose) -> bool:
        """A held scan of a confirmed time line, processed now in stamp order (it was usable when
        it came); False when it failed (counted as in process())."""
        try:
            self._step(stamp, r, pose)
        except Exception as err:  # as in process(): count, log, go on with the rest
            log.exception("held scan at %r not processed", stamp)
            return self._skip("internal_error", f"{type(err).__name__}: {err}")
        return True

    def _step(self, stamp, r, pose) -> None:
        """One usable scan through the front end, the detector and the map."""
        front = self.front_end(r, pose, segment=not self.whole_scan)
        for k, v in front.segmentation.refused.items():
            self._stats[f"segments_refused_{k}"] += v
        detections, ok, occluded = self._detect_front(front)
        if self.on_detections is not None:
            self.on_detections(stamp, detections)
        occlusion = OcclusionTest.from_geometry(
            front.blocking(),
            self.geometry,
            self.map_config.occlusion_margin,
            self.map_config.occlusion_fraction,
        )
        partial = occluded[ok]
        self.semantic_map.step(
            stamp,
            detections,
            robot_pose=pose,
            calib=Calibration.from_pose(*front.sensor_in_h),
            occluded_fn=occlusion.occluded,
            partial=partial,
            hidden_fn=occlusion.hidden_fraction,
        )
        self._stats["scans_processed"] += 1

    def _count_glitches(self) -> None:
        """Held scans the clock dropped (a scan came on the current line, or off both lines)."""
        n = self.clock.take_discarded()
        if n:
            self._skip("clock_glitch", f"{n} held scan(s) dropped: their stamps were off the time line", n)

    @property
    def last_stamp(self) -> float | None:
        """The newest stamp of the scan clock's current time line (None before the first scan)."""
        return self.clock.last

    def _restart_map(self, last, stamp) -> None:
        """Time jumped (back, or far forward) and the new line is confirmed: the map restarts
        at ``stamp``; ids go on."""
        log.warning("the scan clock jumped from %s to %s s: the map restarts (input.clock_*)", last, stamp)
        self._stats["clock_resets"] += 1
        self.semantic_map.reset()

    @property
    def whole_scan(self) -> bool:
        """The detector reads the whole level scan (one pass), not the segments."""
        return bool(getattr(self.detector, "whole_scan", False))

    def _detect_front(self, front):
        """``(detections, usable mask, occluded flag per raw detection)`` of one front-end result."""
        if self.whole_scan:
            groups = self.detector.detect_scan(front.level)
            z = groups.ellipses
            ok = usable(z)
            self._stats["detections"] += int(ok.sum())
            self._stats["detections_invalid"] += int((~ok).sum())
            return z[ok], ok, groups.occluded
        detections, ok = self._detect(front.segments)
        return detections, ok, np.array([seg.occluded for seg in front.segmentation.segments], bool)

    def _detect(self, segments: np.ndarray) -> np.ndarray:
        if len(segments) == 0:
            return np.zeros((0, 5)), np.zeros(0, bool)
        z = np.asarray(self.detector.detect(segments), dtype=np.float64)
        ok = usable(z)
        self._stats["detections"] += int(ok.sum())
        self._stats["detections_invalid"] += int((~ok).sum())
        return z[ok], ok

    def detect(self, ranges, geometry: LidarGeometry | None = None, robot_pose=(0, 0, 0)) -> np.ndarray:
        """``(K, 5)`` ellipses seen in one scan (sensor frame, after the front end); the map is untouched.
        Bad input raises ``ValueError`` (:class:`InputError`) naming the problem."""
        with self._lock:
            r = self._scan(ranges, geometry)
            pose = as_pose6(robot_pose, self.input.max_abs_position)
            return self._detect_front(self.front_end(r, pose, segment=not self.whole_scan))[0]

    # --- output --------------------------------------------------------------------------------
    def map(self, stamp=None, confirmed_only: bool = False) -> list[MapElement]:
        """The map predicted to ``stamp`` (s; None: the last scan's time). A stamp that is not a
        finite number within ``input.max_abs_stamp`` raises ``ValueError``."""
        with self._lock:
            return self._map(
                None if stamp is None else as_stamp(stamp, self.input.max_abs_stamp), confirmed_only
            )

    def _map(self, stamp, confirmed_only):
        o = self.semantic_map.output(stamp)
        keep = np.flatnonzero(o["confirmed"]) if confirmed_only else range(len(o["id"]))
        return [
            MapElement(
                id=int(o["id"][i]),
                t=o["t"][i],
                v=o["v"][i],
                psi=float(o["psi"][i]),
                w=float(o["w"][i]),
                r=o["r"][i],
                confirmed=bool(o["confirmed"][i]),
                cov_t=o["cov_t"][i],
                cov_v=o["cov_v"][i],
                var_psi=float(o["var_psi"][i]),
                var_w=float(o["var_w"][i]),
                cov_r=o["cov_r"][i],
                last_update=float(o["last_update"][i]),
            )
            for i in keep
        ]

    def stats(self) -> dict:
        """Counts of what was processed, skipped and why, refused, matched, created, deleted."""
        with self._lock:
            return self._counts()

    def _counts(self) -> dict:
        out = dict(self._stats)
        out.update({f"map_{k}": v for k, v in self.semantic_map.stats.items()})
        out["elements"] = len(self.semantic_map)
        if self.clock.pending:
            out["clock_held"] = self.clock.pending  # usable scans waiting on a new time line
        return out
