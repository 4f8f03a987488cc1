"""Every detector on the same scans: the paper's Table V for all of them, with their cost.

Classical fits run on a subsample of each split (they are slow; the size is in the JSON);
the CNNs run through the runtime detector on their exported ONNX graphs. A classical fit that
gives no ellipse (too few or collinear points, divergence) is scored with the fallback a user
would get, the centroid of the hits with the dataset's mean radii, and counted as ``no_fit``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ellipsemap.data import SparseSplit
from ellipsemap.evaluation import errors

# The paper's numbers (docs/paper.md): Table V (loss on test), and Table IV (test) for the CNNs.
PAPER = {
    "least_squares": {"loss": 0.34349},
    "ransac": {"loss": 0.37044},
    "alexnet": {"loss": 0.01695, "mse": 0.00874, "mae": 0.01528},
    "vgg": {"loss": 0.01408, "mse": 0.00445, "mae": 0.01214},
}


@dataclass
class Scored:
    name: str
    pred: dict  # split -> (N, 5)
    target: dict  # split -> (N, 5)
    ms_per_scan: float
    ms_batch10: float
    no_fit: dict  # split -> fraction


def fallback(segments: np.ndarray, geometry, mean_radii) -> np.ndarray:
    """Centroid of the hits and the mean radii: what a user gets when a fit fails."""
    pts = geometry.to_points(segments)
    centre = np.nanmean(pts, axis=1)
    out = np.zeros((len(segments), 5))
    out[:, :2] = centre
    out[:, 3:] = mean_radii
    return out


def time_detector(detect, segments: np.ndarray, repeats: int) -> tuple[float, float]:
    """Median ms for one segment, and for a batch of 10, per call of ``detect``."""
    one, ten = [], []
    for i in range(repeats):
        s = segments[i % len(segments)][None]
        t = time.perf_counter()
        detect(s)
        one.append(time.perf_counter() - t)
        b = segments[(np.arange(10) + i) % len(segments)]
        t = time.perf_counter()
        detect(b)
        ten.append(time.perf_counter() - t)
    return 1e3 * float(np.median(one)), 1e3 * float(np.median(ten))


def score(name, detect, splits: dict, geometry, mean_radii, repeats: int) -> Scored:
    pred, target, no_fit = {}, {}, {}
    for split, (segments, params) in splits.items():
        p = np.asarray(detect(segments), dtype=np.float64)
        bad = ~np.all(np.isfinite(p), axis=1)
        if bad.any():
            p[bad] = fallback(segments[bad], geometry, mean_radii)
        pred[split], target[split] = p, params.astype(np.float64)
        no_fit[split] = float(bad.mean())
    test = splits.get("test", next(iter(splits.values())))[0]
    ms1, ms10 = time_detector(detect, test, repeats)
    return Scored(name, pred, target, ms1, ms10, no_fit)


def to_json(scored: list[Scored], sizes: dict) -> dict:
    out = {}
    for s in scored:
        entry = {
            split: {**errors.summarize(s.pred[split], s.target[split]), "no_fit": s.no_fit[split]}
            for split in s.pred
        }
        entry["ms_per_scan"] = s.ms_per_scan
        entry["ms_per_10_segments"] = s.ms_batch10
        entry["scans_evaluated"] = sizes[s.name]
        out[s.name] = entry
    return out


class ScanCache:
    """The first ``limits[kind][split]`` scans of every split, gathered once per kind of detector
    (the classical fits are slow and see a subsample; the CNNs see more)."""

    def __init__(self, root, splits, limits: dict):
        self.root, self.splits, self.limits, self._data = Path(root), list(splits), dict(limits), {}
        self.geometry = SparseSplit.open(self.root, "test", limit=1).geometry

    def __call__(self, kind: str) -> dict:
        if kind not in self._data:
            out = {}
            for split in self.splits:
                ds = SparseSplit.open(self.root, split, limit=self.limits[kind][split])
                out[split] = ds.gather(np.arange(len(ds)), fill=np.nan)
            self._data[kind] = out
        return self._data[kind]

    def mean_radii(self, n: int) -> np.ndarray:
        """The fallback's radii: the mean of the first ``n`` training labels."""
        return SparseSplit.open(self.root, "train", limit=n).params[:, 3:].mean(0)

    def figure_cut(self, scored: list[Scored]) -> tuple[list[Scored], np.ndarray]:
        """Every detector's test predictions cut to the scans all of them saw, and those scans."""
        n = min(len(s.target["test"]) for s in scored)
        segments = self("classical" if "classical" in self._data else "cnn")["test"][0][:n]
        cut = [
            Scored(
                s.name,
                {"test": s.pred["test"][:n]},
                {"test": s.target["test"][:n]},
                s.ms_per_scan,
                s.ms_batch10,
                s.no_fit,
            )
            for s in scored
        ]
        return cut, segments
