"""The whole system in the loop: a scenario simulated, fed to SituationAwareness, scored.

Per scan the runtime gets the scan and the robot pose, exactly as on the robot; the map it
returns (confirmed elements, predicted to the scan's time) is compared with the truth.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ellipsemap.sim.metrics import ClearMot, element_errors, gospa, table_row
from ellipsemap.sim.scenario import Scenario
from ellipsemap.sim.simulate import Simulation


@dataclass
class Trace:
    """What the map said about one object over a run."""

    stamps: list = field(default_factory=list)
    estimate: list = field(default_factory=list)  # [tx, ty, psi, rx, ry] of the matched element
    truth: list = field(default_factory=list)
    ids: list = field(default_factory=list)
    lost: int = 0  # frames after the first detection with no element


@dataclass
class RunResult:
    scenario: str
    traces: dict  # object id -> Trace
    mot: dict | None
    gospa_mean: float | None
    ms_per_scan: float
    n_scans: int
    stats: dict
    frames: list = field(default_factory=list)  # (stamp, ranges, robot pose, elements, truth), if kept
    switches: list = field(default_factory=list)  # id changes of an object's estimate (see run)


def run(
    scenario: Scenario,
    make_sa,
    *,
    seed: int = 0,
    duration=None,
    gate: float = 1.0,
    mot_distance: float = 0.5,
    gospa_c: float = 1.0,
    gospa_p: float = 2.0,
    visible_hits: int = 5,
    memory: float = 5.0,
    keep_frames: bool = False,
) -> RunResult:
    """Simulate ``scenario`` and map it with ``make_sa()``.

    Per object, the confirmed element nearest to it within ``gate`` m is its estimate. For
    CLEAR-MOT and GOSPA the truth at a scan is what the map can be asked to know: the objects
    seen (``visible_hits`` returns) within the last ``memory`` s that are still inside the
    field of view and range window, visible or hidden behind a nearer object.

    ``switches``: every change of the id estimating an object, with how long the object was
    unseen (fewer than ``visible_hits`` returns; the longest unseen spell overlapping the time
    between its last estimate under the old id and this one, ``hidden_s``) and whether the old
    element was gone from the map by then (``old_deleted``): a switch after the object was hidden
    longer than the map keeps an unseen element is expected; any other one is the map's fault.
    """
    sim = Simulation(scenario, seed=seed)
    geometry = scenario.world.geometry
    sa = make_sa()
    traces: dict[int, Trace] = {}
    mot = ClearMot(mot_distance)
    gospas, kept = [], []
    last_seen: dict[int, float] = {}
    unseen: dict[int, list] = {}  # object id -> [[start, end], ...] unseen runs
    switches = []
    spent = 0.0
    n = 0
    previous_stamp = None
    for frame in sim.frames(duration):
        t0 = time.perf_counter()
        sa.process(frame.stamp, frame.ranges, frame.robot_pose)
        everything = sa.map(frame.stamp)
        elements = [e for e in everything if e.confirmed]
        spent += time.perf_counter() - t0
        alive = {e.id for e in everything}
        n += 1
        est_xy = np.array([e.t for e in elements]).reshape(-1, 2)
        for obj, hits in zip(frame.objects(), frame.n_hits):
            trace = traces.setdefault(obj.id, Trace())
            truth = np.array([obj.t[0], obj.t[1], obj.psi, obj.rx, obj.ry])
            runs = unseen.setdefault(obj.id, [])
            if hits >= visible_hits:
                last_seen[obj.id] = frame.stamp
            elif runs and runs[-1][1] == previous_stamp:
                runs[-1][1] = frame.stamp
            else:
                runs.append([frame.stamp, frame.stamp])
            d = np.hypot(*(est_xy - obj.t).T) if len(elements) else np.zeros(0)
            if len(d) and d.min() <= gate:
                e = elements[int(d.argmin())]
                if trace.ids and e.id != trace.ids[-1]:
                    since = trace.stamps[-1]
                    hidden = max(
                        (b - a + 1.0 / scenario.rate_hz for a, b in runs if b >= since and a <= frame.stamp),
                        default=0.0,
                    )
                    switches.append(
                        {
                            "object": int(obj.id),
                            "stamp": float(frame.stamp),
                            "old": int(trace.ids[-1]),
                            "new": int(e.id),
                            "hidden_s": float(hidden),
                            "old_deleted": trace.ids[-1] not in alive,
                        }
                    )
                trace.stamps.append(frame.stamp)
                trace.estimate.append([e.t[0], e.t[1], e.psi, e.r[0], e.r[1]])
                trace.truth.append(truth)
                trace.ids.append(e.id)
            elif trace.stamps:
                trace.lost += 1
        known = [
            o
            for o in frame.objects()
            if frame.stamp - last_seen.get(o.id, -np.inf) <= memory
            and in_view(o.t, frame.robot_pose, geometry)
        ]
        truth_xy = np.array([o.t for o in known]).reshape(-1, 2)
        mot.update([o.id for o in known], truth_xy, [e.id for e in elements], est_xy)
        gospas.append(gospa(truth_xy, est_xy, gospa_c, gospa_p))
        if keep_frames:
            kept.append((frame.stamp, frame.ranges, frame.robot_pose, elements, frame.ellipses))
        previous_stamp = frame.stamp
    return RunResult(
        scenario.name,
        traces,
        mot.summary(),
        float(np.mean(gospas)),
        1e3 * spent / max(n, 1),
        n,
        sa.stats(),
        kept,
        switches,
    )


def in_view(t_world, robot_pose, geometry) -> bool:
    """Is a centre inside the sensor's field of view and range window (robot's level frame)?"""
    x, y, yaw = robot_pose[0], robot_pose[1], robot_pose[5]
    dx, dy = t_world[0] - x, t_world[1] - y
    bearing = (np.arctan2(dy, dx) - yaw - geometry.angle_min) % (2 * np.pi)
    return bool(
        bearing <= geometry.angle_max - geometry.angle_min
        and geometry.range_min <= np.hypot(dx, dy) <= geometry.range_max
    )


def single_object_row(result: RunResult) -> dict:
    """The paper's table row for a one-object scenario (its object id 0, or the first)."""
    trace = result.traces[min(result.traces)]
    est, truth = np.array(trace.estimate).reshape(-1, 5), np.array(trace.truth).reshape(-1, 5)
    circle = bool(len(truth) and np.isclose(truth[0, 3], truth[0, 4]))
    row = table_row(element_errors(est, truth), circle)
    row.update(
        ids=sorted(set(trace.ids)),
        frames_mapped=len(trace.stamps),
        frames_lost=trace.lost,
        first_mapped=trace.stamps[0] if trace.stamps else None,
        ms_per_scan=result.ms_per_scan,
    )
    return row
