"""The one-pass detector: its net's vote decoding, loss, export, grouping, scoring and runtime path."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from helpers.onnx_models import circles_model, constant_scan_net

from ellipsemap.evaluation.scenes import match_ellipses, summarise
from ellipsemap.geometry import canonical, points_loss
from ellipsemap.grouping import GroupingConfig, group_votes
from ellipsemap.learn.scan_loss import scan_objective
from ellipsemap.learn.scan_net import ScanNet, macs_of
from ellipsemap.sensor import LidarGeometry

G = LidarGeometry()


def test_a_vote_is_decoded_in_its_beams_polar_frame():
    net = constant_scan_net(z0=0.3, z1=0.1, radius=0.25)
    with torch.no_grad():
        net.head.bias[4] = 0.2  # anisotropy a: rx = 0.25 e^0.2, ry = 0.25 e^-0.2, psi = phi
    ranges = torch.full((1, G.n_beams), 4.0)
    logit, ellipse = net(ranges)
    phi = torch.as_tensor(np.asarray(G.angles), dtype=torch.float32)
    expect_x = 4.3 * torch.cos(phi) - 0.1 * torch.sin(phi)
    expect_y = 4.3 * torch.sin(phi) + 0.1 * torch.cos(phi)
    torch.testing.assert_close(ellipse[0, :, 0], expect_x, atol=1e-5, rtol=0)
    torch.testing.assert_close(ellipse[0, :, 1], expect_y, atol=1e-5, rtol=0)
    torch.testing.assert_close(ellipse[0, :, 2], phi, atol=1e-5, rtol=0)
    torch.testing.assert_close(ellipse[0, 0, 3:], torch.tensor([0.25 * math.exp(0.2), 0.25 * math.exp(-0.2)]))
    assert torch.allclose(logit, torch.full_like(logit, 6.0))


def test_the_net_reads_any_scene_and_its_cost_is_counted():
    net = ScanNet(G, channels=(4, 8))
    # stem: 1081 beams x (4 x 4 x 3 + 4 x 4 x 3); stride 2: 541 x (4 x 8 x 3 + 8 x 8 x 3); merge at
    # 1081: (8 + 4) x 4 x 3; head: 4 x 6
    expect = 1081 * (4 * 4 * 3 + 4 * 4 * 3) + 541 * (4 * 8 * 3 + 8 * 8 * 3) + 1081 * (12 * 4 * 3 + 4 * 6)
    assert macs_of(net) == expect
    net = ScanNet(G)
    x = torch.full((3, G.n_beams), float("nan"))
    x[1, 100:300] = 2.0
    logit, ellipse = net.eval()(x)
    assert logit.shape == (3, G.n_beams) and ellipse.shape == (3, G.n_beams, 5)
    assert torch.isfinite(ellipse).all()  # a miss enters as 0: no NaN reaches the net


def test_every_object_weighs_the_same_in_the_loss_whatever_its_returns():
    """Object 0 has 100 returns each 1 m off in x, object 1 has 4 returns exact: eq. (1) per
    object is (1 + 0) / 2 m, not the returns' mean of 100 / 104."""
    n = 200
    truth = torch.tensor([[3.0, 0.0, 0.0, 0.3, 0.2], [5.0, 1.0, 0.5, 0.2, 0.1]])
    owner = torch.full((1, n), -1)
    owner[0, :100] = 0
    owner[0, 150:154] = 1
    ellipse = torch.zeros(1, n, 5)
    ellipse[0, :100] = truth[0] + torch.tensor([1.0, 0, 0, 0, 0])
    ellipse[0, 150:154] = truth[1]
    ellipse[0, 100:150] = truth[0]
    ellipse[0, 154:] = truth[1]
    hit = torch.ones(1, n, dtype=torch.bool)
    logit = torch.zeros(1, n)
    total, terms = scan_objective(logit, ellipse, hit, owner, truth[None], objectness=1.0, aux_radii=1.0)
    assert terms["points"].item() == pytest.approx(0.5, abs=1e-6)
    assert terms["radii"].item() == pytest.approx(0.0, abs=1e-6)
    assert terms["objectness"].item() == pytest.approx(math.log(2.0), abs=1e-6)
    assert total.item() == pytest.approx(0.5 + math.log(2.0), abs=1e-6)


def test_objectness_per_object_weighs_a_thin_far_object_as_a_near_one():
    """Object 0: 100 returns, all right (logit +20); object 1: 4 returns, all wrong (logit 0).
    Per return the 4 are 4 / 104 of the positives; per object they are half: ln 2 / 2."""
    n = 200
    truth = torch.tensor([[3.0, 0.0, 0.0, 0.3, 0.2], [5.0, 1.0, 0.5, 0.2, 0.1]])
    owner = torch.full((1, n), -1)
    owner[0, :100] = 0
    owner[0, 150:154] = 1
    logit = torch.full((1, n), -20.0)
    logit[0, :100] = 20.0
    logit[0, 150:154] = 0.0
    hit = torch.ones(1, n, dtype=torch.bool)
    ellipse = torch.zeros(1, n, 5)
    per_return = 4 * math.log(2.0) / n
    total, terms = scan_objective(logit, ellipse, hit, owner, truth[None], objectness_objects=0.0)
    assert terms["objectness"].item() == pytest.approx(per_return, rel=1e-4)
    assert terms["objectness_objects"].item() == pytest.approx(math.log(2.0) / 2, rel=1e-4)
    weighted, _ = scan_objective(logit, ellipse, hit, owner, truth[None], objectness_objects=2.0)
    assert (weighted - total).item() == pytest.approx(math.log(2.0), rel=1e-4)
    hit[0, 150:154] = False  # returns that did not come back are on no object in either term
    _, terms = scan_objective(logit, ellipse, hit, owner, truth[None], objectness_objects=1.0)
    assert terms["objectness_objects"].item() < 1e-6


def test_misses_are_out_of_the_objectness_loss():
    owner = torch.full((1, 10), -1)
    hit = torch.zeros(1, 10, dtype=torch.bool)
    hit[0, :2] = True
    logit = torch.full((1, 10), 50.0)
    logit[0, :2] = -50.0  # the two returns: right (negatives); the misses: absurd, but ignored
    _, terms = scan_objective(logit, torch.zeros(1, 10, 5), hit, owner, torch.zeros(1, 1, 5))
    assert terms["objectness"].item() < 1e-10


def _votes_for(ellipses, spread=0.01, n_each=(12, 8), seed=0):
    rng = np.random.default_rng(seed)
    votes, prob = [], []
    for e, n in zip(ellipses, n_each):
        v = np.repeat(np.asarray(e, float)[None], n, axis=0)
        v[:, :2] += rng.normal(0, spread, (n, 2))
        votes.append(v)
        prob.append(np.full(n, 0.9))
    return np.concatenate(prob), np.concatenate(votes)


def test_the_orientation_is_averaged_at_the_doubled_angle_weighted_by_anisotropy():
    """Votes at psi = +-(pi/2 - 0.05) are one orientation (psi = pi/2, not 0); a near circle's psi
    hardly counts."""
    base = np.array([3.0, 0.0, 0.0, 0.2, 0.1])
    votes = np.repeat(base[None], 6, axis=0)
    votes[:3, 2], votes[3:5, 2] = math.pi / 2 - 0.05, -(math.pi / 2 - 0.05)
    votes[5, 2:] = [0.0, 0.15, 0.1499]  # a near circle at psi 0
    groups = group_votes(np.full(6, 0.9), votes, np.full(6, 3.0), GroupingConfig(min_votes=3))
    assert len(groups.ellipses) == 1
    psi = groups.ellipses[0, 2]
    assert abs(abs(psi) - math.pi / 2) < 0.02


def test_two_touching_objects_are_two_groups():
    a, b = [3.0, 0.0, 0.2, 0.2, 0.15], [3.0, 0.37, -0.3, 0.2, 0.15]  # outlines 2 cm apart
    prob, votes = _votes_for([a, b])
    groups = group_votes(prob, votes, np.full(len(prob), 3.0), GroupingConfig())
    assert len(groups.ellipses) == 2
    found = sorted(groups.ellipses.tolist(), key=lambda e: e[1])
    assert np.abs(np.array(found)[:, :2] - np.array([a, b])[:, :2]).max() < 0.02
    np.testing.assert_allclose(np.array(found)[:, 2:], np.array([a, b])[:, 2:], atol=1e-6)
    assert [len(m) for m in sorted(groups.members, key=len)] == [8, 12]


def test_weak_and_stray_votes_make_no_object():
    prob, votes = _votes_for([[3.0, 0.0, 0.0, 0.2, 0.1]], n_each=(10,))
    stray = np.array([[6.0, 2.0, 0.0, 0.3, 0.2], [6.0, 2.01, 0.0, 0.3, 0.2]])
    prob = np.concatenate([prob, [0.95, 0.95], np.full(5, 0.2)])
    votes = np.concatenate([votes, stray, np.repeat(stray[:1], 5, axis=0) + [0, -3, 0, 0, 0]])
    groups = group_votes(prob, votes, np.full(len(prob), 3.0), GroupingConfig(min_votes=3))
    assert len(groups.ellipses) == 1  # two strong votes are fewer than min_votes; five weak ones do not vote
    assert groups.ellipses[0, 0] == pytest.approx(3.0, abs=0.02)


def test_an_object_beside_a_nearer_return_is_flagged_occluded():
    ranges = np.full(40, np.nan)
    ranges[10:20] = 5.0
    ranges[21] = 3.0  # something nearer right after its last beam
    ranges[30:38] = 5.0
    prob = np.where(np.isfinite(ranges), 0.9, 0.0)
    prob[21] = 0.0
    votes = np.zeros((40, 5))
    votes[:, 3:] = [0.2, 0.1]
    votes[10:20, :2] = [5.1, 0.0]
    votes[30:38, :2] = [5.1, 2.0]

    def flags(cfg, ranges=ranges):
        groups = group_votes(prob, votes, ranges, cfg)
        return groups.occluded[np.argsort(groups.ellipses[:, 1])].tolist()

    assert flags(GroupingConfig(occlusion_beams=2)) == [True, False]  # 2 beams past its last one
    assert flags(GroupingConfig(occlusion_beams=1)) == [False, False]  # out of a 1-beam reach
    right_beside = ranges.copy()
    right_beside[20], right_beside[21] = 3.0, np.nan
    assert flags(GroupingConfig(), right_beside) == [True, False]  # the default reach: 1 beam


def _grouping_by_hand(prob, votes, ranges, cfg):
    """The grouping of the module docstring, one vote at a time in plain Python: the reference
    of the vectorised one."""
    order = sorted(
        (b for b in range(len(prob)) if _votes_here(prob[b], votes[b], ranges[b], cfg)),
        key=lambda b: -prob[b],
    )
    free, objects = list(order), []
    while free and len(objects) < cfg.max_objects:
        seed = free.pop(0)
        x, y, _, rx, ry = votes[seed]
        reach = max(cfg.min_reach, cfg.radius * min(rx, ry))
        mine = [seed] + [b for b in free if math.hypot(votes[b][0] - x, votes[b][1] - y) <= reach]
        if len(mine) < cfg.min_votes:
            continue  # the seed is spent, its neighbours stay free
        free = [b for b in free if b not in mine]
        objects.append(sorted(mine))
    ellipses, occluded = [], []
    for mine in objects:
        w = np.array([prob[b] for b in mine])
        e = np.array([canonical(votes[b]) for b in mine])
        lrx, lry = np.log(e[:, 3]), np.log(e[:, 4])
        a = w * (lrx - lry + 1e-9)
        psi = 0.5 * math.atan2((a * np.sin(2 * e[:, 2])).sum(), (a * np.cos(2 * e[:, 2])).sum())
        mean = lambda v: (w * v).sum() / w.sum()  # noqa: E731
        ellipses.append(
            canonical([mean(e[:, 0]), mean(e[:, 1]), psi, math.exp(mean(lrx)), math.exp(mean(lry))])
        )
        first, last, n, k = mine[0], mine[-1], len(ranges), cfg.occlusion_beams
        near = [b for b in range(first - k, first) if 0 <= b and ranges[b] < ranges[first]]
        near += [b for b in range(last + 1, last + k + 1) if b < n and ranges[b] < ranges[last]]
        occluded.append(bool(near) or first < k or last > n - 1 - k)
    return objects, np.array(ellipses).reshape(-1, 5), occluded


def _votes_here(p, vote, r, cfg):
    return (
        p > cfg.threshold
        and math.isfinite(r)
        and all(map(math.isfinite, vote))
        and vote[3] > 0
        and vote[4] > 0
    )


@pytest.mark.parametrize("seed", range(6))
def test_the_grouping_is_the_one_vote_at_a_time_reference(seed):
    """Random scans of clustered, stray, weak, broken and swapped-radii votes, a few objects near
    the field's edge: the same objects, members, ellipses and occlusion flags as the reference."""
    rng = np.random.default_rng(seed)
    n = 300
    centres = rng.uniform(-4, 4, (8, 2))
    votes = np.empty((n, 5))
    owner = rng.integers(0, len(centres), n)
    votes[:, :2] = centres[owner] + rng.normal(0, 0.05, (n, 2))
    votes[:, 2] = rng.uniform(-3, 3, n)
    votes[:, 3:] = rng.uniform(0.05, 0.5, (n, 2))  # either radius may be the larger
    prob = rng.uniform(0, 1, n)
    ranges = rng.uniform(1, 8, n)
    ranges[rng.random(n) < 0.1] = np.nan
    votes[rng.random(n) < 0.03, 4] = np.nan
    votes[rng.random(n) < 0.03, 3] = -0.1
    cfg = GroupingConfig(
        min_votes=int(rng.integers(1, 8)),
        max_objects=int(rng.integers(3, 12)),
        occlusion_beams=int(rng.integers(0, 4)),
    )
    objects, ellipses, occluded = _grouping_by_hand(prob, votes, ranges, cfg)
    groups = group_votes(prob, votes, ranges, cfg)
    assert len(objects) >= 2
    assert [m.tolist() for m in groups.members] == objects
    np.testing.assert_allclose(groups.ellipses, ellipses, rtol=1e-9, atol=1e-12)
    assert groups.occluded.tolist() == occluded
    np.testing.assert_allclose(groups.score, [prob[m].mean() for m in objects])


def test_matched_pairs_carry_each_found_objects_hidden_share():
    """The export measures the detection noise on whole views: each pair comes with the hidden
    share of its own object (an unfound one before it in the slots shifts nothing), and a share
    outside (0, 1] is a config error before any work."""
    from types import SimpleNamespace

    from ellipsemap.compose import ConfigError
    from ellipsemap.learn.scan_export import export_one_pass, matched_pairs

    objects = np.array(
        [
            [[3.0, 0.0, 0.0, 0.3, 0.2], [5.0, 2.0, 0.0, 0.3, 0.2], [7.0, -2.0, 0.0, 0.4, 0.2]],
            [[2.0, -1.0, 0.0, 0.2, 0.1], [6.0, 0.0, 0.0, 0.4, 0.2], [4.0, 3.0, 0.0, 0.2, 0.2]],
        ]
    )

    class Scenes(SimpleNamespace):
        def __len__(self):
            return len(self.objects)

    scenes = Scenes(
        objects=objects,
        visible=np.array([[20, 9, 15], [12, 30, 7]]),
        hidden=np.array([[0.0, 0.5, 0.6], [0.3, 0.8, 0.0]]),
    )
    # slot 1 of each scene goes unfound: the found slots after it keep their own shares
    found = {0: objects[0][[2, 0]] + [0.02, 0, 0, 0, 0], 1: objects[1][[2, 0]]}
    det, truth, hidden = matched_pairs(lambda i: found[i], scenes, 2)
    assert len(det) == len(truth) == len(hidden) == 4
    by_x = {float(t[0]): h for t, h in zip(truth, hidden)}
    assert by_x == {3.0: 0.0, 7.0: pytest.approx(0.6), 2.0: pytest.approx(0.3), 4.0: 0.0}
    np.testing.assert_allclose(det[:, 1:], truth[:, 1:])
    for bad in (0.0, 1.5):
        with pytest.raises(ConfigError, match="one_pass_sigma_hidden"):
            export_one_pass(None, None, None, SimpleNamespace(one_pass_sigma_hidden=bad), {}, None)


def test_the_net_decodes_its_head_as_shape_to_ellipse():
    """The net decodes the log shape on the channel axis; it must stay the per-segment heads'
    :func:`shape_to_ellipse` (the same psi and radii from the same head output)."""
    from ellipsemap.learn.models import shape_to_ellipse

    torch.manual_seed(0)
    net = ScanNet(G, channels=(4, 8)).eval()
    with torch.no_grad():
        net.head.weight.normal_(0, 2.0)  # shapes from circles to needles, radii up to the clamp
        net.head.bias[3] = 9.0  # some beams past LOG_RADIUS_MAX: the clamp is compared too
    head = {}
    net.head.register_forward_hook(lambda m, i, out: head.setdefault("out", out))
    ranges = torch.as_tensor(np.random.default_rng(0).uniform(0.5, 9.5, (3, G.n_beams)), dtype=torch.float32)
    with torch.no_grad():
        _, ellipse = net(ranges)
    psi, radii = shape_to_ellipse(head["out"][:, 3:6].transpose(1, 2))
    phi = torch.as_tensor(np.asarray(G.angles), dtype=torch.float32)
    torch.testing.assert_close(ellipse[..., 2], psi.squeeze(-1) + phi)
    torch.testing.assert_close(ellipse[..., 3:], radii)
    assert (radii[..., 0] > radii[..., 1]).any() and torch.isclose(radii, torch.exp(torch.tensor(10.0))).any()


def test_matching_pairs_one_to_one_within_the_objects_radius():
    objects = np.array(
        [[3.0, 0.0, 0.0, 0.3, 0.2], [3.0, 0.7, 0.0, 0.3, 0.2], [8.0, 0.0, 0.0, 0.2, 0.1], [np.nan] * 5]
    )
    visible = np.array([20, 20, 3, 0])  # the third shows too few returns to count
    det = np.array(
        [[3.05, 0.0, 0.0, 0.3, 0.2], [3.0, 0.05, 0.0, 0.3, 0.2], [8.0, 0.02, 0.0, 0.2, 0.1], [5, 5, 0, 1, 1]]
    )
    m = match_ellipses(det, objects, visible)
    assert m.counts.tolist() == [True, True, False, False]
    assert m.found.tolist() == [True, False, False, False]  # two detections, one object: one found
    assert m.false == 2  # the duplicate and the one far from everything; the faint object's is not false
    assert m.faint == 1  # ... nor right: left out of the precision
    assert m.loss[0] == pytest.approx(points_loss(det[:1], objects[:1])[0])
    s = summarise([m])
    assert s["recall"] == pytest.approx(0.5) and s["precision"] == pytest.approx(1 / 3)


def test_an_object_that_counts_wins_a_detection_over_a_faint_one():
    objects = np.array([[3.0, 0.0, 0.0, 0.3, 0.2], [3.05, 0.0, 0.0, 0.3, 0.2], [0.0, 0.0, 0.0, 0.0, 0.0]])
    det = np.array([[3.04, 0.0, 0.0, 0.3, 0.2]])  # nearer the faint one; the zero row is an unused slot
    m = match_ellipses(det, objects, np.array([20, 2, 0]))
    assert m.found.tolist() == [True, False, False] and m.faint == 0 and m.false == 0


def test_scene_scores_bin_every_object_by_gap_and_hidden_fraction():
    from ellipsemap.evaluation.one_pass import score_scenes

    class Scenes:  # two scenes: an object alone (gap inf), two touching ones
        ranges = np.zeros((2, 4))
        objects = np.array(
            [[[3, 0, 0, 0.3, 0.2], [np.nan] * 5], [[5, 0, 0, 0.3, 0.2], [5, 0.62, 0, 0.3, 0.2]]]
        )
        visible = np.array([[20, 0], [20, 20]])
        gap = np.array([[np.inf, np.nan], [0.01, 0.01]])
        hidden = np.array([[0.0, np.nan], [0.3, 1.0]])

        def __len__(self):
            return 2

    found = {0: np.array([[3, 0, 0, 0.3, 0.2]]), 1: np.array([[5, 0.6, 0, 0.3, 0.2]])}
    calls = iter(range(2))
    s = score_scenes("x", lambda r: found[next(calls)], Scenes())
    assert sum(r["objects"] for r in s.by_gap) == s.overall["objects"] == 3
    assert sum(r["objects"] for r in s.by_hidden) == 3
    assert s.by_gap[-1]["objects"] == 1 and s.by_gap[-1]["recall"] == 1.0  # alone, [0.3, inf]
    assert s.by_gap[0]["objects"] == 2 and s.by_gap[0]["recall"] == 0.5


def test_scene_scores_in_two_parts_pool_to_the_scores_of_all():
    """The apart target scores the scenes after the tables' and pools them with the tables' rows:
    the same table as scoring every scene at once, the bins both parts fill included."""
    from ellipsemap.evaluation.one_pass import pooled_rows, score_scenes

    lone, pair = [[3, 0, 0, 0.3, 0.2], [np.nan] * 5], [[5, 0, 0, 0.3, 0.2], [5, 0.62, 0, 0.3, 0.2]]

    class Scenes:  # alone and found; a touching pair, one found; alone and missed; alone and found
        ranges = np.arange(4.0)[:, None] * np.ones((4, 4))
        objects = np.array([lone, pair, lone, lone])
        visible = np.array([[20, 0], [20, 20], [20, 0], [20, 0]])
        gap = np.array([[np.inf, np.nan], [0.01, 0.01], [np.inf, np.nan], [np.inf, np.nan]])
        hidden = np.array([[0.0, np.nan], [0.3, 1.0], [0.0, np.nan], [0.0, np.nan]])

        def __len__(self):
            return 4

    found = {
        0: [[3, 0, 0, 0.3, 0.2]],
        1: [[5, 0.6, 0, 0.3, 0.2]],
        2: np.zeros((0, 5)),
        3: [[3, 0, 0, 0.3, 0.2]],
    }
    detect = lambda r: np.asarray(found[int(r[0])], float).reshape(-1, 5)  # noqa: E731
    whole = score_scenes("x", detect, Scenes())
    assert whole.by_gap[-1]["objects"] == 3 and whole.by_gap[-1]["found"] == 2  # alone: 2 of 3
    for cut in (1, 2, 3):
        first, rest = (
            score_scenes("x", detect, Scenes(), n=cut),
            score_scenes("x", detect, Scenes(), start=cut),
        )
        assert first.by_gap[-1]["objects"] and rest.by_gap[-1]["objects"]  # both parts fill the bin
        assert pooled_rows(first.by_gap, rest.by_gap) == whole.by_gap
    with pytest.raises(ValueError, match="no scene to score"):
        score_scenes("x", detect, Scenes(), start=4)


def test_the_report_counts_misses_where_objects_are_apart_against_the_reference():
    from ellipsemap.evaluation.one_pass_report import targets

    def score(apart_recall, close_recall):  # 100 objects touching, 200 with nothing within 0.3 m
        return {
            "by_gap": [
                {"lo": 0.0, "hi": 0.05, "objects": 100, "recall": close_recall},
                {"lo": 0.3, "hi": math.inf, "objects": 200, "recall": apart_recall},
            ]
        }

    want = {"single_ratio": 1.1, "touching_gap": 0.05, "touching_recall": 0.95, "apart_gap": 0.3}

    def apart(one, ref, whole_split=None):
        results = {"one_pass": "scan", "reference": "vgg", "targets": want, "single": {}, "timing": {}}
        results["multi"] = {"scan": one, **({"vgg": ref} if ref else {})}
        results["n_scenes"] = 50
        if whole_split is not None:
            results["apart"] = whole_split
        return next(t for t in targets(results) if "nothing closer" in t[0])

    _, measured, met = apart(score(0.99, 1.0), score(0.995, 0.5))  # 2 misses against 1
    assert measured == "2 of 200 missed in 50 scenes (vgg: 1)" and met is False
    assert apart(score(0.995, 1.0), score(0.995, 0.5))[2] is True  # as many: no loss
    assert apart(score(0.995, 1.0), None)[2] is None  # no reference: nothing to compare
    # more scenes scored for this target alone decide it, not the tables' fewer
    more = {
        "n_scenes": 400,
        "by_gap": {"scan": score(1.0, 1.0)["by_gap"], "vgg": score(0.995, 1.0)["by_gap"]},
    }
    _, measured, met = apart(score(0.99, 1.0), score(0.995, 0.5), more)
    assert measured == "0 of 200 missed in 400 scenes (vgg: 1)" and met is True


def test_the_apart_target_takes_the_tables_scoring_when_asked_for_no_more_scenes():
    """``one_pass.apart_scenes`` at most the tables' scenes: their scoring, with their count (not
    the fewer asked for); a reference not scored is left out; below 1 is a clear error."""
    from types import SimpleNamespace

    from omegaconf import OmegaConf

    from ellipsemap.compose import ConfigError
    from ellipsemap.stages.one_pass import _apart_scores

    rows = [{"lo": 0.3, "hi": math.inf, "objects": 10, "recall": 0.9}]
    multi = {"scan": SimpleNamespace(by_gap=rows), "vgg": SimpleNamespace(by_gap=rows[:0])}
    cfg = OmegaConf.create({"paths": {"scenes": "/nonexistent"}})  # not read: nothing more to score
    c = OmegaConf.create({"one_pass": "scan", "reference": "vgg", "apart_scenes": 500})
    out = _apart_scores(cfg, c, {"scan": None, "vgg": None}, multi, 2000)
    assert out == {"n_scenes": 2000, "by_gap": {"scan": rows, "vgg": []}}
    assert _apart_scores(cfg, c, {"scan": None}, multi, 2000)["by_gap"] == {"scan": rows}
    with pytest.raises(ConfigError, match="apart_scenes=0"):
        _apart_scores(cfg, OmegaConf.merge(c, {"apart_scenes": 0}), {"scan": None}, multi, 2000)


def test_export_matches_a_float64_torch_run(tmp_path):
    from ellipsemap.learn.scan_export import export_scan_onnx, scan_parity

    torch.manual_seed(0)
    net = ScanNet(G).eval()
    with torch.no_grad():  # a net whose objectness and votes vary from beam to beam
        for p in net.parameters():
            p.add_(0.05 * torch.randn_like(p))
    card = export_scan_onnx(net, tmp_path / "scan.onnx", extra={"grouping": {"threshold": 0.5}})
    assert card["kind"] == "scan" and card["sensor"]["n_beams"] == G.n_beams
    rng = np.random.default_rng(1)
    scans = rng.uniform(0.5, 9.5, (4, G.n_beams))
    scans[:, :200] = np.nan
    diff = scan_parity(net, tmp_path / "scan.onnx", scans)
    assert diff["objectness"] < 1e-4 and diff["votes"] < 1e-3


def _first_conv(model):
    return next(n for n in model.graph.node if n.op_type == "QLinearConv")


def test_the_plane_form_of_the_net_computes_what_the_net_computes():
    """as_plane (1 x k 2D convs over (B, C, 1, beams), the exported form) against the net, float64,
    on scans with misses; its weights are copies, not the net's own."""
    from ellipsemap.learn.scan_net import as_plane

    torch.manual_seed(0)
    net = ScanNet(G, channels=(8, 12, 16, 24)).double().eval()
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.05 * torch.randn_like(p))
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm1d):  # statistics of their own, not the identity
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
    plane = as_plane(net)
    assert plane.plane and not net.plane
    assert not any(isinstance(m, torch.nn.Conv1d) for m in plane.modules())
    rng = np.random.default_rng(2)
    scans = torch.tensor(rng.uniform(0.5, 9.5, (3, G.n_beams)))
    scans[:, 300:420] = float("nan")
    with torch.no_grad():
        (la, ea), (lb, eb) = net(scans), plane(scans)
    assert torch.allclose(la, lb, atol=1e-10) and torch.allclose(ea, eb, atol=1e-10)
    with torch.no_grad():
        next(plane.parameters()).add_(1.0)
    assert torch.allclose(net(scans)[0], la)  # the net is untouched
    # in training, batch statistics: the same outputs and the same running statistics after a step
    net.train()
    plane = as_plane(net)
    assert plane.training
    (la, ea), (lb, eb) = net(scans), plane(scans)
    assert torch.allclose(la, lb, atol=1e-10) and torch.allclose(ea, eb, atol=1e-10)
    bn1 = [m for m in net.modules() if isinstance(m, torch.nn.BatchNorm1d)]
    bn2 = [m for m in plane.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    assert len(bn1) == len(bn2)
    assert all(torch.allclose(a.running_mean, b.running_mean) for a, b in zip(bn1, bn2))
    net.down[0][0].dilation = (2,)
    with pytest.raises(ValueError, match="not a plain strided conv"):
        as_plane(net)


def test_the_exported_graph_reads_no_shapes_and_its_int8_graph_keeps_no_float_relu(tmp_path):
    """The levels' lengths are constants of the beams, so no slice of the graph reads a tensor's
    shape at run time; static int8 quantises the ReLUs that feed the skip concats, so ONNX Runtime
    folds every one into its integer conv (a float ReLU would sit between a dequantize and a
    quantize, costing both), and the nearest upsampling, which then runs on the integers with no
    dequantize and quantize of its own (the same values: it only copies them); the int8 votes
    stay near the float ones."""
    import onnx
    import onnxruntime as ort

    from ellipsemap.learn.int8 import quantize_int8
    from ellipsemap.learn.scan_export import export_scan_onnx

    torch.manual_seed(0)
    net = ScanNet(G, channels=(8, 12, 16)).eval()
    export_scan_onnx(net, tmp_path / "scan.onnx")
    graph = onnx.load(str(tmp_path / "scan.onnx")).graph
    constants = {o for n in graph.node if n.op_type == "Constant" for o in n.output}
    constants |= {t.name for t in graph.initializer}
    slices = [n for n in graph.node if n.op_type == "Slice"]
    assert slices and all(n.input[2] in constants for n in slices)  # every slice's end is a constant
    rng = np.random.default_rng(0)
    scans = rng.uniform(0.5, 9.5, (64, G.n_beams)).astype(np.float32)
    scans[:, 500:700] = np.nan
    quantize_int8(tmp_path / "scan.onnx", tmp_path / "scan.int8.onnx", scans, 7)
    opts = ort.SessionOptions()
    opts.optimized_model_filepath = str(tmp_path / "optimized.onnx")
    opts.log_severity_level = 3
    ort.InferenceSession(str(tmp_path / "scan.int8.onnx"), opts, providers=["CPUExecutionProvider"])
    optimized = [n.op_type for n in onnx.load(str(tmp_path / "optimized.onnx")).graph.node]
    assert "Relu" not in optimized
    assert optimized.count("QLinearConv") == 2 * 3 + 2 + 1  # every conv, the head too (none kept float here)
    # every upsampling takes its integers as they come, not a dequantized copy
    model = onnx.load(str(tmp_path / "optimized.onnx"))
    made_by = {o: n.op_type for n in model.graph.node for o in n.output}
    resizes = [n for n in model.graph.node if n.op_type == "Resize"]
    assert len(resizes) == 2 and all(made_by.get(n.input[0]) != "DequantizeLinear" for n in resizes)
    # exported as a plane, the integer U-Net keeps ONNX Runtime's channels-last layout throughout:
    # no transpose before an upsampling, a concat or a conv (a rank-3 graph has one at each)
    first = _first_conv(model)
    for n in model.graph.node:
        if n.op_type in ("Resize", "QLinearConv") and n is not first:
            assert made_by.get(n.input[0]) != "Transpose", n.name
        if n.op_type == "QLinearConcat":  # (Y scale, Y zero point, then each X, its scale, zero point)
            assert all(made_by.get(x) != "Transpose" for x in n.input[2::3]), n.name
    assert optimized.count("Transpose") <= 3
    outs = {}
    for name in ("scan", "scan.int8"):
        sess = ort.InferenceSession(str(tmp_path / f"{name}.onnx"), providers=["CPUExecutionProvider"])
        outs[name] = sess.run(None, {"ranges": scans[:8]})
    assert np.abs(outs["scan.int8"][0] - outs["scan"][0]).max() < 0.05


def test_the_runtime_runs_the_one_pass_detector_on_the_level_scan_without_segmentation(tmp_path):
    """Through ONNX Runtime, the front end and the map: the map gets exactly the grouped votes
    of the level scan, two touching circles that segmentation merges into one segment give
    objects on both (the hand-set net votes for the point 0.06 m behind each return)."""
    from ellipsemap.runtime import SituationAwareness
    from ellipsemap.runtime.one_pass import OnePassDetector

    path = circles_model(tmp_path, radius=0.06)
    truth = np.array([[3.0, -0.07, 0.0, 0.06, 0.06], [3.0, 0.07, 0.0, 0.06, 0.06]])  # 2 cm apart
    ranges = G.cast(truth)
    per_segment = SituationAwareness.with_classical("sensor_aware")
    assert len(per_segment.front_end(ranges, (0, 0, 0, 0, 0, 0)).segments) == 1  # segmentation merges them
    sa = SituationAwareness.from_model(path)
    assert sa.whole_scan and sa.detector.grouping.radius == 1.5  # the card's grouping
    expected = OnePassDetector.from_onnx(path).detect_scan(ranges).ellipses
    got = sa.detect(ranges)
    np.testing.assert_allclose(got, expected)
    assert len(got) >= 2
    for t in truth:  # every circle has an object within its radius
        assert np.min(np.linalg.norm(got[:, :2] - t[:2], axis=1)) < 0.06
    before = sa.stats()["detections"]
    for k in range(3):
        assert sa.process(0.05 * k, ranges, (0.0, 0.0, 0.0))
    assert sa.stats()["detections"] - before == 3 * len(expected)
    assert len(sa.map()) >= 2
    assert SituationAwareness.from_model(path, grouping__radius=0.6).detector.grouping.radius == 0.6
