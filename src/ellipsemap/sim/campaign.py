"""The sitl campaign: every detector through every scenario, the runs spread over processes.

Each (detector, scenario) run is independent and seeded by the scenario alone, so the results do
not depend on how many workers ran them or in which order; only ``ms_per_scan`` does (the
workers share the machine).
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from ellipsemap.runtime import SituationAwareness
from ellipsemap.sim import report
from ellipsemap.sim.scenario import Scenario
from ellipsemap.sim.sitl import run, single_object_row


@dataclass(frozen=True)
class DetectorSpec:
    """A detector by value, so that a worker process can build its own runtime from it: an
    exported model (``onnx``, with ``threads`` ONNX Runtime threads, None for the runtime config's)
    or a classical fit (``classical``, its conf/detector settings)."""

    name: str
    onnx: str | None = None
    classical: dict | None = None
    threads: int | None = None

    def __call__(self):
        if self.classical is not None:
            return SituationAwareness.with_classical(self.name, detector_config=dict(self.classical))
        overrides = {} if self.threads is None else {"threads": self.threads}
        return SituationAwareness.from_model(self.onnx, **overrides)


@dataclass(frozen=True)
class Job:
    detector: DetectorSpec
    scenario: Scenario
    scene: bool  # a multi-object scene (CLEAR-MOT) rather than a table's row
    figure: str | None = None  # where to draw the estimate against the truth (table rows)
    keep_frames: bool = False  # the animated scene's frames come back with its result


def run_job(job: Job, kw: dict) -> tuple[Job, dict, list]:
    """One run: its row (a table's) or its CLEAR-MOT summary (a scene's), and its kept frames."""
    r = run(job.scenario, job.detector, keep_frames=job.keep_frames, **kw)
    if not job.scene:
        if job.figure is not None:
            report.figure_trace(
                job.figure, r.traces[min(r.traces)], f"{job.scenario.name} ({job.detector.name})"
            )
        return job, single_object_row(r), []
    summary = {
        **r.mot,
        "gospa": r.gospa_mean,
        "ms_per_scan": r.ms_per_scan,
        "scans": r.n_scans,
        "ids_per_object": {str(k): sorted(set(t.ids)) for k, t in r.traces.items()},
        "switches": r.switches,
        "stats": r.stats,
    }
    return job, summary, r.frames


def run_campaign(jobs: list[Job], kw: dict, workers: int, on_done=None) -> dict:
    """``{job index: (summary, frames)}`` for every job, ``workers`` processes at a time (1: here,
    in order). ``on_done(job)`` is called as each one finishes (a progress bar)."""
    out = {}
    if workers <= 1:
        for i, job in enumerate(jobs):
            _, summary, frames = run_job(job, kw)
            out[i] = (summary, frames)
            if on_done:
                on_done(job)
        return out
    # the multi-object scenes are the longest runs: start them first so no worker idles at the end
    order = sorted(range(len(jobs)), key=lambda i: not jobs[i].scene)
    # spawn: a worker starts clean (no ONNX Runtime session or thread pool inherited by fork)
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(run_job, jobs[i], kw): i for i in order}
        for f in as_completed(futures):
            job, summary, frames = f.result()
            out[futures[f]] = (summary, frames)
            if on_done:
                on_done(job)
    return out


def figure_name(figures: Path, scenario: str) -> Path:
    return figures / f"sitl_{scenario.replace('/', '_').replace('=', '')}.png"
