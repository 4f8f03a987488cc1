"""The semantic map: one error-state EKF per ellipse, kept in stacked arrays.

``SemanticMap.step`` is the tracker loop of Fig. 3's last component, verb by verb:
predict every element to the scan's time (eqs. 8-12; the velocity of an element unseen for a
while decays, Singer's model), associate the predictions with the
detections (gate, pi flip, global assignment; then a second gate, allowing for a manoeuvre, for
the recently seen elements left over), update the matched elements (eqs. 13-15),
coast the rest (a miss unless predictably occluded), confirm, delete, and initiate new elements
from the detections left over (eqs. 16-20) that lie outside every element.

All elements share one filter time. Their states live in ``(n, 9)`` / ``(n, 8, 8)`` arrays so
that every step is a handful of batched numpy calls; :class:`Element` objects are snapshots
handed out by :attr:`SemanticMap.elements` and :meth:`SemanticMap.predicted`.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ellipsemap.mapping.association import Association, GlobalNearestNeighbour
from ellipsemap.mapping.config import MappingConfig
from ellipsemap.mapping.element import (
    E_T,
    E_TH,
    E_V,
    E_W,
    NDX,
    NX,
    NZ,
    X_R,
    X_T,
    X_V,
    X_W,
    Element,
    coast_decay,
    coasted_time,
    detection_noise,
    fx,
    hx,
    initiate,
    manoeuvre_noise,
    measurement_jacobian,
    output_cov_r,
    output_params,
    process_noise,
    transition_matrix,
    update,
    update_position,
)
from ellipsemap.mapping.frames import as_calibration, planar_pose
from ellipsemap.mapping.lifecycle import Confirmer, Deleter, DuplicateTest

# s: stamps are floats (20 Hz is 0.05 s, not exact in binary); "within a horizon" allows this much
STAMP_TOLERANCE = 1e-6


@dataclass
class StepResult:
    """What one :meth:`SemanticMap.step` did, by element id."""

    updated: list[int] = field(default_factory=list)  # ids updated, in detection order below
    detections: list[int] = field(default_factory=list)  # detection index that updated each
    flipped: list[bool] = field(default_factory=list)  # whether that detection was turned by pi
    missed: list[int] = field(default_factory=list)
    occluded: list[int] = field(default_factory=list)
    initiated: list[int] = field(default_factory=list)
    deleted: list[int] = field(default_factory=list)


def _keep(assoc: Association, keep: np.ndarray) -> dict:
    """The matched pairs of ``assoc`` selected by ``keep``, as fields for ``dataclasses.replace``."""
    return {
        name: getattr(assoc, name)[keep] for name in ("elements", "detections", "z", "R", "d2", "hypothesis")
    }


class SemanticMap:
    """A map of ellipses from detections in the sensor frame and the (given) robot pose."""

    def __init__(self, config: MappingConfig | None = None, **overrides):
        cfg = config or MappingConfig()
        self.config = cfg = cfg.replace(**overrides) if overrides else cfg
        self.associator = GlobalNearestNeighbour(cfg.gate_probability, cfg.axis_swap, cfg.assignment_cost)
        self.confirmer = Confirmer(cfg.confirm_hits, cfg.confirm_window)
        self.deleter = Deleter(cfg.max_age, cfg.max_position_trace, cfg.max_tentative_misses)
        self.duplicates = DuplicateTest(cfg.duplicate_fraction)
        self.time: float | None = None
        self.stats: Counter = Counter()
        self._next_id = 0
        self._x = np.zeros((0, NX))
        self._P = np.zeros((0, NDX, NDX))
        self._id = np.zeros(0, dtype=np.int64)
        self._created = np.zeros(0)
        self._last_update = np.zeros(0)
        self._last_seen = np.zeros(0)  # last whole or partial view: the coast's decay starts after it
        self._last_explained = np.zeros(0)
        self._hits = np.zeros(0, dtype=np.int64)
        self._misses = np.zeros(0, dtype=np.int64)
        self._history = np.zeros(0, dtype=np.uint64)
        self._confirmed = np.zeros(0, dtype=bool)
        self._seen_whole = np.zeros(0, dtype=bool)  # ever seen in a whole view (not only cut off)
        self._candidates = np.zeros((0, 3))  # recurring partial views: world x, y and scans seen

    _BOOK = (
        "_x",
        "_P",
        "_id",
        "_created",
        "_last_update",
        "_last_seen",
        "_last_explained",
        "_hits",
        "_misses",
        "_history",
        "_confirmed",
        "_seen_whole",
    )

    def __len__(self) -> int:
        return len(self._id)

    @property
    def ids(self) -> np.ndarray:
        return self._id.copy()

    # --- the loop -----------------------------------------------------------------------------
    def step(
        self,
        stamp,
        detections,
        R=None,
        robot_pose=None,
        calib=None,
        occluded_fn=None,
        partial=None,
        hidden_fn=None,
    ) -> StepResult:
        """Ingest the detections of one scan taken at ``stamp`` (s).

        ``detections`` (K, 5) ``[tx, ty, psi, rx, ry]`` in the sensor frame; ``R`` None (the
        config's detection noise), (5, 5) for all or (K, 5, 5) per detection; ``robot_pose``
        (required) ``(x, y, yaw)`` or ``(x, y, z, roll, pitch, yaw)`` at ``stamp``; ``calib``
        the sensor's pose in the robot (a :class:`Calibration`, ``(x, y, yaw)``, or None: the
        same frame); ``occluded_fn(z_pred (m, 5)) -> bool (m,)`` says which unmatched elements,
        predicted into the sensor frame, could not be seen in this scan (e.g.
        :meth:`ellipsemap.mapping.lifecycle.OcclusionTest.occluded`, which also counts the
        bearings outside the field of view); without it every unmatched element is a miss.
        ``partial`` (K,) bool marks detections of objects that may be cut off (a nearer object
        beside them): gated with the variances of ``R`` times ``partial_inflation`` and only within
        ``partial_reach`` major radii of an element, they keep the element they match alive,
        update only its centre (with sd ``partial_position_sigma``) unless ``hidden_fn(z_pred (m,
        5)) -> (m,)``, the share of each matched element's predicted ellipse that this scan hides
        (:meth:`~ellipsemap.mapping.lifecycle.OcclusionTest.hidden_fraction`), is below
        ``partial_hidden_fraction``: then the element is updated whole with the inflated ``R``. A
        partial view starts an element only when it recurs, clear of every element's reach, in
        ``partial_initiation_scans`` consecutive scans (an object that stays half-hidden is still
        mapped; a cut-off sliver of a mapped object starts nothing). A
        detection centred inside an element starts none either (``initiation_clearance``). A
        confirmed element seen within ``manoeuvre_max_gap`` and left unmatched is gated again with
        a sudden change of velocity allowed (``manoeuvre_sigma_v``; ``stats['manoeuvres']``).
        Detections with a non-finite entry are dropped (``stats['invalid_detections']``); a scan
        older than the map is skipped (``stats['stale_scans']``).
        """
        if robot_pose is None:
            raise TypeError("robot_pose is required: the robot pose is an input of the map (eq. 7)")
        stamp = float(stamp)
        z, R, partial = self._detections(detections, R, partial)
        if self.time is not None and stamp < self.time:
            self.stats["stale_scans"] += 1
            return StepResult()
        pose, cal = planar_pose(robot_pose), as_calibration(calib)
        self.stats["scans"] += 1
        self.stats["detections"] += len(z)

        result = StepResult()
        self._predict(stamp)  # eqs. 8-12
        self._expire(stamp, result)  # before association: an element unseen too long matches nothing
        H = measurement_jacobian(pose, cal)  # eqs. 13-15
        zhat = hx(self._x, pose, cal)
        reach = self.config.partial_reach * zhat[:, 3:5].max(axis=1) if len(zhat) else np.zeros(0)
        within = self._within(stamp, zhat)
        assoc = self.associator.associate(
            zhat, H @ self._P @ H.T, z, R, partial=partial, reach=reach, within=within
        )
        self.stats["partial_views_out_of_reach"] += assoc.out_of_reach
        self.stats["beyond_reach"] += assoc.beyond_reach
        assoc = self._manoeuvres(stamp, assoc, z, R, partial, H, zhat, within)
        assoc = self._explain_partial(stamp, assoc, partial, H, zhat, result, hidden_fn)
        self._update(stamp, assoc, H, zhat, result, partial)
        self._coast(stamp, assoc.unmatched_elements, zhat, occluded_fn, result)
        self._confirmed |= self.confirmer.confirmed(self._history)
        self._delete(stamp, result)
        new = assoc.unmatched_detections
        if len(self):  # the elements left
            zleft = hx(self._x, pose, cal)
            new = new[self._clear_of_elements(z[new], zleft)] if new.size else new
        else:
            zleft = np.zeros((0, NZ))
        views = partial[new]
        may = ~views
        may[views] = self._recurring(new[views], z, zleft, pose, cal)
        new = new[may]
        self._initiate(stamp, z[new], R[new], pose, cal, result, ~partial[new])  # eqs. 16-20
        return result

    def _detections(self, detections, R, partial=None):
        z = np.asarray(detections, dtype=np.float64).reshape(-1, NZ)
        partial = np.zeros(len(z), bool) if partial is None else np.asarray(partial, bool).reshape(len(z))
        cfg = self.config
        if R is None:
            R = detection_noise(z, cfg)
        else:
            R = np.broadcast_to(np.asarray(R, dtype=np.float64), (len(z), NZ, NZ)).copy()
        ok = np.isfinite(z).all(1) & np.isfinite(R).all((1, 2))
        if not ok.all():
            self.stats["invalid_detections"] += int((~ok).sum())
            z, R, partial = z[ok], R[ok], partial[ok]
        if partial.any():  # R -> D R D, D = sqrt(inflation): cut-off views say little of the shape
            d = np.sqrt(np.asarray(cfg.partial_inflation))
            R[partial] *= d[:, None] * d[None, :]
        return z, R, partial

    def _predict(self, stamp):
        """Every element to ``stamp``: ``x = f(x, dt)``, ``P = F P F^T + Q`` (eqs. 8-12), with the
        mean velocity of an element unseen longer than ``coast_decay_after`` decaying (``coast_decay``)."""
        if self.time is not None and stamp > self.time and len(self):
            self._x, self._P = self._predicted_arrays(stamp)
        self.time = stamp

    def _predicted_arrays(self, stamp):
        dt = stamp - self.time
        cfg = self.config
        F = transition_matrix(dt)
        x, P = fx(self._x, dt), F @ self._P @ F.T
        if dt > 0:
            P = P + process_noise(dt, cfg.sigma_a, cfg.sigma_alpha, cfg.sigma_r)
            coasted = coasted_time(self.time, stamp, self._last_seen, cfg.coast_decay_after)
            c = np.flatnonzero(coasted > 0)
            if c.size:
                x[c] = coast_decay(x[c], coasted[c], cfg.coast_decay_time)
        return x, P

    def _within(self, stamp, zhat):
        """``(centres (n, 2), radii (n,))`` in the sensor frame: each element's prediction, and
        how far its object could have strayed from it since it was last seen (``reach_speed``
        times the time unseen), plus ``reach_margin`` and its major radius (a detection's centre
        scatters with the object's size)."""
        cfg = self.config
        radii = cfg.reach_margin + zhat[:, 3:5].max(axis=1) + cfg.reach_speed * (stamp - self._last_seen)
        return zhat[:, :2], radii

    def _manoeuvres(self, stamp, assoc: Association, z, R, partial, H, zhat, within=None) -> Association:
        """A second chance for the confirmed elements left unmatched that were updated within
        ``manoeuvre_max_gap``: gated again, with a sudden change of velocity (sd
        ``manoeuvre_sigma_v``, made at the last update or ``manoeuvre_horizon`` ago, whichever is
        longer) added to their covariance, against the detections left over that
        would start a new element (whole views outside every element's ellipse; one inside an
        element starts nothing, and is better left out than allowed to kick the velocity). An
        object that turns back within a scan (a walker at the end of its path) lands outside the
        gate of a constant-velocity prediction, and would otherwise start a new element and lose
        its id; matched here, the element is updated with the inflated covariance, so its velocity
        follows at once."""
        cfg = self.config
        e, d = assoc.unmatched_elements, assoc.unmatched_detections
        if cfg.manoeuvre_sigma_v <= 0 or e.size == 0 or d.size == 0:
            return assoc
        e = e[self._confirmed[e] & (stamp - self._last_update[e] <= cfg.manoeuvre_max_gap + STAMP_TOLERANCE)]
        d = d[~partial[d]]
        d = d[~self._inside_elements(z[d], zhat)]  # those would start nothing: no manoeuvre needed
        if e.size == 0 or d.size == 0:
            return assoc
        since = np.maximum(stamp - self._last_update[e], cfg.manoeuvre_horizon)
        P = self._P[e] + np.stack([manoeuvre_noise(h, cfg.manoeuvre_sigma_v) for h in since])
        reach = None if within is None else (within[0][e], within[1][e])
        m = self.associator.associate(zhat[e], H @ P @ H.T, z[d], R[d], within=reach)
        if m.elements.size == 0:
            return assoc
        self._P[e[m.elements]] = P[m.elements]
        self.stats["manoeuvres"] += int(m.elements.size)
        pairs = {
            name: np.concatenate([getattr(assoc, name), getattr(m, name)])
            for name in ("z", "R", "d2", "hypothesis")
        }
        pairs["elements"] = np.concatenate([assoc.elements, e[m.elements]])
        pairs["detections"] = np.concatenate([assoc.detections, d[m.detections]])
        order = np.argsort(pairs["elements"], kind="stable")
        pairs = {name: v[order] for name, v in pairs.items()}
        return dataclasses.replace(
            assoc,
            **pairs,
            unmatched_elements=np.setdiff1d(assoc.unmatched_elements, pairs["elements"]),
            unmatched_detections=np.setdiff1d(assoc.unmatched_detections, pairs["detections"]),
        )

    def _update(self, stamp, assoc: Association, H, zhat, result, partial):
        """The matched elements: EKF update with the detection as matched (eqs. 13-15)."""
        e = assoc.elements
        if e.size == 0:
            return
        self._x[e], self._P[e], _, _ = update(
            self._x[e], self._P[e], assoc.z, assoc.R, H, zhat[e], self.config.min_radius
        )
        self._hits[e] += 1
        self._misses[e] = 0
        self._seen_whole[e] |= ~partial[assoc.detections]
        self._history[e] = ((self._history[e] << np.uint64(1)) | np.uint64(1)) & self.confirmer.window
        self._last_update[e] = self._last_seen[e] = self._last_explained[e] = stamp
        result.updated = self._id[e].tolist()
        result.detections = assoc.detections.tolist()
        result.flipped = assoc.flipped.tolist()
        self.stats["matched"] += int(e.size)
        self.stats["matched_flipped"] += int(assoc.flipped.sum())

    def _explain_partial(
        self, stamp, assoc: Association, partial, H, zhat, result, hidden_fn=None
    ) -> Association:
        """A partial view (cut off by a nearer object) that matched an element explains why the
        element is not seen whole: it is kept alive like an occluded one and only its centre is
        updated (a cut-off shape would pull its orientation and radii, and through them its turn
        rate; its centre, loosely, still bounds where the object is). Where ``hidden_fn`` says
        the scan hides less than ``partial_hidden_fraction`` of the element's predicted ellipse,
        the view is nearly whole: it stays in ``assoc`` for the full update, with its inflated R."""
        part = partial[assoc.detections]
        if part.any():
            k = np.flatnonzero(part)
            whole = ~self._seen_whole[assoc.elements[k]]  # nothing better is known of its shape
            if hidden_fn is not None and self.config.partial_hidden_fraction > 0:  # 0: no ray casting
                hidden = np.asarray(hidden_fn(zhat[assoc.elements[k]]), float)
                whole |= hidden < self.config.partial_hidden_fraction
            part[k[whole]] = False
            self.stats["partial_views_updated_whole"] += int(whole.sum())
        if not part.any():
            return assoc
        e = assoc.elements[part]
        sigma = self.config.partial_position_sigma
        if sigma > 0:
            R = np.broadcast_to(np.eye(2) * sigma**2, (e.size, 2, 2))
            self._x[e], self._P[e] = update_position(self._x[e], self._P[e], assoc.z[part], R, H, zhat[e])
        self._last_seen[e] = self._last_explained[e] = stamp
        result.occluded += self._id[e].tolist()
        self.stats["partial_views"] += int(part.sum())
        return dataclasses.replace(assoc, **_keep(assoc, ~part))

    def _coast(self, stamp, unmatched, zhat, occluded_fn, result):
        """Unmatched elements keep their prediction; a miss unless predictably occluded."""
        if unmatched.size == 0:
            return
        occluded = (
            np.zeros(unmatched.size, dtype=bool)
            if occluded_fn is None
            else np.asarray(occluded_fn(zhat[unmatched]), dtype=bool).reshape(-1)
        )
        hidden, missed = unmatched[occluded], unmatched[~occluded]
        self._last_explained[hidden] = stamp
        self._misses[missed] += 1
        self._history[missed] = (self._history[missed] << np.uint64(1)) & self.confirmer.window
        result.occluded += self._id[hidden].tolist()
        result.missed = self._id[missed].tolist()
        self.stats["occluded"] += int(hidden.size)
        self.stats["missed"] += int(missed.size)

    def _expire(self, stamp, result):
        """Delete the elements unseen longer than ``max_age`` or whose predicted position is
        lost (``max_position_trace``), before they are associated: after a long gap the grown gate
        of an old element would otherwise hand its id to whatever object is nearest."""
        if not len(self):
            return
        gone = self.deleter.expired(stamp, self._last_explained, self._P)
        if gone.any():
            self.stats["expired"] += int(gone.sum())
            self._remove(gone, result)

    def _remove(self, gone, result):
        result.deleted += self._id[gone].tolist()
        self.stats["deleted"] += int(gone.sum())
        for name in self._BOOK:
            setattr(self, name, getattr(self, name)[~gone])

    def reset(self) -> None:
        """Forget every element and the map's time (the clock jumped); ids continue from the last."""
        for name in self._BOOK:
            setattr(self, name, getattr(self, name)[:0])
        self._candidates = np.zeros((0, 3))
        self.time = None
        self.stats["resets"] += 1

    def _delete(self, stamp, result):
        if not len(self):
            return
        gone = self.deleter.to_delete(stamp, self._last_explained, self._P, self._confirmed, self._misses)
        twin = self.duplicates.to_delete(self._x[:, X_T], self._x[:, X_R].max(axis=1), self._hits)
        self.stats["merged"] += int((twin & ~gone).sum())
        gone |= twin
        if gone.any():
            self._remove(gone, result)

    def _recurring(self, views, z, zleft, pose, cal) -> np.ndarray:
        """(len(views),) which unmatched partial views ``views`` (indices into ``z``) may start an
        element: those that recur, clear of every element's reach (``partial_reach`` major radii),
        within ``partial_initiation_radius`` of the same place in the world in
        ``partial_initiation_scans`` consecutive scans. Candidates not seen again are dropped."""
        cfg = self.config
        if cfg.partial_initiation_scans <= 0:
            self._candidates = np.zeros((0, 3))
            return np.zeros(len(views), bool)
        clear = np.ones(len(views), bool)
        if len(views) and len(zleft):
            d = np.hypot(*(z[views, None, :2] - zleft[None, :, :2]).transpose(2, 0, 1))
            clear = (d > cfg.partial_reach * zleft[None, :, 3:5].max(axis=2)).all(axis=1)
        if not clear.any():
            self._candidates = np.zeros((0, 3))
            return np.zeros(len(views), bool)
        world = initiate(
            z[views], np.broadcast_to(np.eye(NZ), (len(views), NZ, NZ)), pose, cal, 0.0, 0.0, cfg.min_radius
        )[0][:, X_T]
        old = self._candidates
        counts = np.ones(len(views))
        for i in np.flatnonzero(clear):
            if len(old):
                d = np.hypot(*(old[:, :2] - world[i]).T)
                j = int(d.argmin())
                if d[j] <= cfg.partial_initiation_radius:
                    counts[i] = old[j, 2] + 1
        start = clear & (counts >= cfg.partial_initiation_scans)
        keep = clear & ~start
        self._candidates = np.column_stack([world[keep], counts[keep]]) if keep.any() else np.zeros((0, 3))
        self.stats["partial_initiations"] += int(start.sum())
        return start

    def _clear_of_elements(self, z, zhat) -> np.ndarray:
        """Which detections may start an element: those whose centre lies outside every element
        (its ellipse, radii times ``initiation_clearance``; 0 = no test). Two solid objects do not
        overlap, so a detection centred inside an element is that element's object seen badly
        (outside its gate), not a new one; a new element there would be a duplicate that steals
        the object's id until the duplicate test removes it."""
        ok = ~self._inside_elements(z, zhat)
        self.stats["initiations_suppressed"] += int((~ok).sum())
        return ok

    def _inside_elements(self, z, zhat) -> np.ndarray:
        """(K,) whether each detection's centre lies inside an element's ellipse, radii times
        ``initiation_clearance`` (all False when 0)."""
        c = self.config.initiation_clearance
        if not (len(z) and len(zhat) and c > 0):
            return np.zeros(len(z), dtype=bool)
        d = z[:, None, :2] - zhat[None, :, :2]  # (K, n, 2) sensor frame
        u = np.stack([np.cos(zhat[:, 2]), np.sin(zhat[:, 2])], -1)  # each element's major axis
        along = (d * u).sum(-1) / (c * zhat[:, 3])
        across = (d[..., 1] * u[:, 0] - d[..., 0] * u[:, 1]) / (c * zhat[:, 4])
        return (along**2 + across**2 < 1.0).any(axis=1)

    def _initiate(self, stamp, z, R, pose, cal, result, whole=None):
        """New tentative elements from the unassociated detections (eqs. 16-20); ``whole`` (K,)
        whether each is a whole view (else a recurring partial one)."""
        k = len(z)
        if k == 0:
            return
        cfg = self.config
        x, P = initiate(z, R, pose, cal, cfg.init_sigma_v, cfg.init_sigma_w, cfg.min_radius)
        ids = np.arange(self._next_id, self._next_id + k, dtype=np.int64)
        self._next_id += k
        new = dict(
            _x=x,
            _P=P,
            _id=ids,
            _created=np.full(k, stamp),
            _last_update=np.full(k, stamp),
            _last_seen=np.full(k, stamp),
            _last_explained=np.full(k, stamp),
            _hits=np.ones(k, dtype=np.int64),
            _misses=np.zeros(k, dtype=np.int64),
            _history=np.ones(k, dtype=np.uint64),
            _confirmed=self.confirmer.confirmed(np.ones(k, dtype=np.uint64)),
            _seen_whole=np.ones(k, bool) if whole is None else np.asarray(whole, bool),
        )
        for name in self._BOOK:
            setattr(self, name, np.concatenate([getattr(self, name), new[name]]))
        result.initiated = ids.tolist()
        self.stats["initiated"] += k

    # --- reading the map ----------------------------------------------------------------------
    @property
    def elements(self) -> list[Element]:
        """Snapshots of every element at the map's time."""
        return self._snapshots(self._x, self._P, self.time)

    def predicted(self, stamp) -> list[Element]:
        """Snapshots of every element predicted to ``stamp``; the filter is not changed.

        Before the map's time the state is extrapolated back at constant velocity and
        ``P = F P F^T`` (no noise is taken away, no decay undone).
        """
        if self.time is None or not len(self):
            return []
        x, P = self._predicted_arrays(float(stamp))
        return self._snapshots(x, P, float(stamp))

    def output(self, stamp=None) -> dict[str, np.ndarray]:
        """Every element's output as stacked arrays, at ``stamp`` (None: the map's time; else
        predicted as :meth:`predicted` does), the filter unchanged: ``id``, ``t``, ``v``,
        ``psi``, ``w``, ``r`` (canonical, as :attr:`Element.params`), ``confirmed``,
        ``last_update`` and the covariances ``cov_t``, ``cov_v``, ``var_psi``, ``var_w``,
        ``cov_r``. The whole map in one pass, for the runtime's output after every scan.
        The arrays are the caller's: nothing in them is the filter's own."""
        if stamp is None or self.time is None or not len(self) or float(stamp) == self.time:
            x, P = self._x, self._P  # at the map's time: nothing to predict
        else:
            x, P = self._predicted_arrays(float(stamp))
        params = output_params(x)
        return {
            "id": self._id.copy(),
            "t": x[:, X_T].copy(),
            "v": x[:, X_V].copy(),
            "psi": params[:, 2],
            "w": x[:, X_W].copy(),
            "r": params[:, 3:5],
            "confirmed": self._confirmed.copy(),
            "last_update": self._last_update.copy(),
            "cov_t": P[:, E_T, E_T].copy(),
            "cov_v": P[:, E_V, E_V].copy(),
            "var_psi": P[:, E_TH, E_TH].copy(),
            "var_w": P[:, E_W, E_W].copy(),
            "cov_r": output_cov_r(x, P),
        }

    def element(self, id) -> Element:
        i = np.nonzero(self._id == id)[0]
        if i.size == 0:
            raise KeyError(id)
        return self._snapshots(self._x[i], self._P[i], self.time)[0]

    def _snapshots(self, x, P, stamp):
        mask = self.confirmer.window
        return [
            Element(
                id=int(self._id[i]),
                x=x[i].copy(),
                P=P[i].copy(),
                stamp=stamp,
                created=float(self._created[i]),
                last_update=float(self._last_update[i]),
                last_explained=float(self._last_explained[i]),
                last_seen=float(self._last_seen[i]),
                hits=int(self._hits[i]),
                misses=int(self._misses[i]),
                confirmed=bool(self._confirmed[i]),
                history=int(self._history[i] & mask),
            )
            for i in range(len(x))
        ]
