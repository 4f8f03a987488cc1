"""The scan clock's state machine (runtime/clock.py) and the runtime through clock faults: a lone
glitch either way leaves the map and its ids as they were, a real jump either way restarts the
map after ``clock_confirm_scans`` usable scans, tolerating on the new line what the old one
tolerates, and nothing latches."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ellipsemap.runtime import SituationAwareness
from ellipsemap.runtime.clock import ACCEPT, CONFIRMED, DUPLICATE, HELD, STALE, ScanClock
from ellipsemap.sensor import LidarGeometry

G = LidarGeometry()
RATE = 20.0
A = [3.0, 0.5, 0.3, 0.3, 0.2]  # one static object
FWD, BACK, STEP, K = 60.0, 1.0, 0.5, 5


def clock(**kw) -> ScanClock:
    return ScanClock(
        kw.get("fwd", FWD), kw.get("back", BACK), kw.get("step", STEP), kw.get("backward", "reset"), K
    )


def scan(rng):
    return G.cast(np.asarray([A], float)) + rng.normal(0, 0.01, G.n_beams)


def mapped(n=40, t0=0.0, **overrides):
    """A runtime that has confirmed A after ``n`` scans from ``t0``; returns (sa, next stamp, ids)."""
    sa = SituationAwareness.with_classical("direct", **overrides)
    rng = np.random.default_rng(0)
    for k in range(n):
        assert sa.process(t0 + k / RATE, scan(rng), (0.0, 0.0, 0.0))
    ids = {e.id for e in sa.map() if e.confirmed}
    assert ids
    return sa, t0 + n / RATE, ids


def confirmed_ids(sa):
    return {e.id for e in sa.map() if e.confirmed}


# --- the state machine ----------------------------------------------------------------------------


def test_on_the_line_stale_and_duplicate():
    c = clock()
    assert c.judge(10.0)[0] == ACCEPT
    assert c.judge(10.05)[0] == ACCEPT
    assert c.judge(10.05)[0] == DUPLICATE
    assert c.judge(9.5)[0] == STALE  # within the backward tolerance: out of order
    assert c.judge(10.05 + STEP)[0] == ACCEPT  # the largest step taken at once
    assert c.last == pytest.approx(10.55)


@pytest.mark.parametrize("off", [STEP + 0.01, 5.0, 59.0, 3600.0, -1.2, -100.0, -1e9])
def test_a_lone_stamp_off_the_line_is_held_then_dropped(off):
    c = clock()
    c.judge(100.0)
    assert c.judge(100.0 + off, "glitch")[0] == HELD and c.pending == 1
    assert c.judge(100.05)[0] == ACCEPT  # the old line goes on: the held scan was a glitch
    assert c.pending == 0 and c.take_discarded() == 1 and c.last == 100.05


@pytest.mark.parametrize("jump, restart", [(3600.0, True), (30.0, False), (-50.0, True), (-1.5, True)])
def test_a_line_confirmed_by_k_scans_gives_them_back_in_order(jump, restart):
    c = clock()
    c.judge(100.0)
    stamps = [100.0 + jump + k / RATE for k in (1, 0, 2, 4, 3)]  # swapped pairs on the new line
    results = [c.judge(s, f"scan at {s}") for s in stamps]
    assert [v for v, _ in results] == [HELD] * (K - 1) + [CONFIRMED]
    confirmation = results[-1][1]
    assert confirmation.restart == restart
    assert [t for t, _ in confirmation.held] == sorted(stamps)
    assert [p for _, p in confirmation.held] == [f"scan at {s}" for s in sorted(stamps)]
    assert c.last == max(stamps) and c.pending == 0


def test_refuse_never_confirms_a_line_behind():
    c = clock(backward="refuse")
    c.judge(100.0)
    assert [c.judge(50.0 + k / RATE)[0] for k in range(20)] == [STALE] * 20
    assert c.last == 100.0


def test_a_far_glitch_does_not_stop_a_new_line_being_confirmed():
    c = clock()
    c.judge(100.0)
    assert c.judge(5000.0)[0] == HELD  # a glitch, then the real jump elsewhere
    verdicts = [c.judge(200.0 + k / RATE)[0] for k in range(K)]
    assert verdicts == [HELD] * (K - 1) + [CONFIRMED] and c.take_discarded() == 1


def test_the_step_must_fit_the_forward_jump():
    with pytest.raises(ValueError, match="clock_max_step"):
        ScanClock(10.0, 1.0, 20.0)
    with pytest.raises(ValueError, match="clock_max_step"):
        ScanClock(10.0, 1.0, 0.0)


# --- property: nothing latches -------------------------------------------------------------------

GLITCHES = st.lists(
    st.one_of(
        st.floats(-1e9, 1e9, allow_nan=False),
        st.floats(-5.0, 5.0, allow_nan=False),  # near the old line (stamps 0 .. 2 s)
        st.just(0.0),
        st.sampled_from([1.7e9, 1.7e18 / 1e9]),
    ),
    max_size=30,
)


def off_the_good_line(glitches, start, end):
    """Glitches that are not stamps of the good line: a stamp within a step of the line's span
    is taken as one of its scans (nothing in a stamp tells them apart)."""
    lo, hi = start - BACK - STEP, end + BACK + STEP
    return [g for g in glitches if not lo <= g <= hi]


@settings(max_examples=300, deadline=None)
@given(
    old=st.integers(0, 40),
    glitches=GLITCHES,
    start=st.one_of(st.floats(-1e6, 1e6, allow_nan=False), st.none()),
    later=st.integers(1, 40),
    swap=st.booleans(),
)
def test_after_k_good_scans_on_one_line_every_later_one_is_taken(old, glitches, start, later, swap):
    """The good line is the old one going on (``start`` None) or one that is not the old line's
    past (a line starting in it is that line's late scans)."""
    c = clock()
    for k in range(old):
        c.judge(k / RATE)
    if start is None:
        start = old / RATE
    assume(not -BACK - STEP <= start <= old / RATE)
    good = [start + k / RATE for k in range(K + later)]
    for g in off_the_good_line(glitches, good[0], good[-1]):
        c.judge(g)
    head = good[:K]
    if swap:  # the new line's first scans out of order, as the old line may be
        head[1], head[2] = head[2], head[1]
    for s in head:
        c.judge(s)
    verdicts = [c.judge(s)[0] for s in good[K:]]
    assert verdicts == [ACCEPT] * later


# --- the runtime through clock faults ----------------------------------------------------------


def test_a_real_jump_with_disorder_on_the_new_line_is_confirmed():
    sa, t, ids = mapped()
    jump = t + 100.0  # past clock_max_forward_jump: a new time line
    rng = np.random.default_rng(1)
    stamps = [jump + k / RATE for k in range(400)]
    for m in range(0, 400, 4):  # one pair in every four arrives swapped
        stamps[m + 1], stamps[m + 2] = stamps[m + 2], stamps[m + 1]
    before = sa.stats()["scans_processed"]
    for s in stamps:
        sa.process(s, scan(rng), (0, 0, 0))
    st_ = sa.stats()
    assert st_["clock_resets"] == 1 and st_.get("skipped_clock_glitch", 0) == 0
    # on the confirmed line the late one of each swapped pair is out of order, as on the old line
    assert st_["scans_processed"] - before >= 295 and st_["skipped_stale_stamp"] <= 100
    assert confirmed_ids(sa)  # mapped again


def test_a_real_jump_is_confirmed_by_usable_scans_only():
    sa, t, ids = mapped()
    rng = np.random.default_rng(2)
    jump = t + 100.0
    for k in range(100):
        pose = (np.nan, 0, 0) if k % 5 == 4 else (0, 0, 0)  # every fifth scan unusable
        sa.process(jump + k / RATE, scan(rng), pose)
    st_ = sa.stats()
    assert st_["clock_resets"] == 1 and st_["skipped_bad_pose"] == 20
    assert st_["scans_processed"] == 40 + 80  # every usable scan of the new line, held ones too


@pytest.mark.parametrize("ahead", [1.5, 5.0, 30.0])
def test_one_glitched_stamp_ahead_keeps_every_id(ahead):
    sa, t, ids = mapped()
    rng = np.random.default_rng(3)
    assert not sa.process(t + ahead, scan(rng), (0, 0, 0))
    for k in range(40):
        assert sa.process(t + k / RATE, scan(rng), (0, 0, 0))
    st_ = sa.stats()
    assert st_["skipped_clock_glitch"] == 1 and "clock_resets" not in st_
    assert st_.get("map_expired", 0) == 0 and confirmed_ids(sa) == ids


def test_a_zeroed_stamp_in_an_epoch_stream_keeps_every_id():
    t0 = 1.7e9
    sa, t, ids = mapped(t0=t0)
    rng = np.random.default_rng(4)
    for k in range(60):
        stamp = 0.0 if k in (10, 35) else t + k / RATE
        sa.process(stamp, scan(rng), (0, 0, 0))
    st_ = sa.stats()
    assert st_["skipped_clock_glitch"] == 2 and "clock_resets" not in st_
    assert st_["scans_processed"] == 40 + 58 and confirmed_ids(sa) == ids


def test_a_scan_delivered_late_is_skipped_not_a_restart():
    sa, t, ids = mapped()
    rng = np.random.default_rng(5)
    for k in range(20):
        sa.process(t + k / RATE, scan(rng), (0, 0, 0))
        if k == 10:
            sa.process(t + k / RATE - 1.2, scan(rng), (0, 0, 0))  # 1.2 s late
    st_ = sa.stats()
    assert st_["skipped_clock_glitch"] == 1 and "clock_resets" not in st_
    assert confirmed_ids(sa) == ids


@settings(max_examples=12, deadline=None)
@given(glitches=GLITCHES, start=st.floats(-1e6, 1e6, allow_nan=False), later=st.integers(1, 10))
def test_the_runtime_takes_every_good_scan_after_k_on_one_line(glitches, start, later):
    sa = SituationAwareness.with_classical("direct")
    empty = np.full(G.n_beams, np.nan)  # a view of nothing: cheap, and processed
    for k in range(10):
        sa.process(k / RATE, empty, (0, 0, 0))
    assume(not -BACK - STEP <= start <= 10 / RATE)  # not the old line's past
    good = [start + k / RATE for k in range(K + later)]
    for g in off_the_good_line(glitches, good[0], good[-1]):
        sa.process(g, empty, (0, 0, 0))
    for s in good[:K]:
        sa.process(s, empty, (0, 0, 0))
    assert [sa.process(s, empty, (0, 0, 0)) for s in good[K:]] == [True] * later
    assert sa.stats().get("skipped_internal_error", 0) == 0


def test_a_late_scan_does_not_join_the_line_after_a_dropout():
    """A scan 1.2 s late is held behind the line; a 0.6 s dropout then puts the next scans ahead
    of it: they are another line, and the late scan is not processed among them."""
    c = clock()
    for k in range(21):
        c.judge(99.0 + k / RATE)  # last 100.0
    assert c.judge(98.8, "late")[0] == HELD
    results = [c.judge(100.6 + k / RATE, k) for k in range(K)]
    verdict, confirmation = results[-1]
    assert verdict == CONFIRMED and not confirmation.restart
    assert [p for _, p in confirmation.held] == list(range(K))  # the late one is not among them
    assert c.take_discarded() == 1


def test_a_new_line_among_interleaved_glitches_is_confirmed():
    c = clock()
    c.judge(100.0)
    verdicts = []
    for k in range(12):
        verdicts.append(c.judge(5000.0 + k / RATE)[0])
        c.judge(-3.0e8 + 1e6 * k)  # a glitch of its own between each two scans
    assert CONFIRMED in verdicts and verdicts[verdicts.index(CONFIRMED) + 1 :] == [ACCEPT] * (
        11 - verdicts.index(CONFIRMED)
    )


def test_every_held_scan_dropped_is_counted():
    c = clock()
    c.judge(100.0)
    c.judge(200.0)
    c.judge(200.05)
    assert c.judge(100.05)[0] == ACCEPT and c.take_discarded() == 2


def test_a_sparse_line_is_taken_at_its_own_pace_once_confirmed():
    """A log decimated to a scan a second: its gaps are over clock_max_step, so its first scans
    are held; once confirmed, its step follows its period and later scans are taken at once, a
    scan 2 s late is out of order (not a new line), and a jump past clock_max_forward_jump still
    waits for confirmation."""
    c = clock()
    verdicts = [c.judge(float(k))[0] for k in range(K + 1)]
    assert verdicts == [ACCEPT] + [HELD] * (K - 1) + [CONFIRMED]
    assert [c.judge(float(k))[0] for k in range(K + 1, K + 20)] == [ACCEPT] * 19
    assert c.step == pytest.approx(4.0) and c.judge(K + 17.0)[0] == STALE
    sparse = clock()
    for k in range(30):
        sparse.judge(20.0 * k)  # a 20 s period: 4 periods are past the 60 s jump
    assert sparse.step == FWD and sparse.judge(20.0 * 29 + 70.0)[0] == HELD


@settings(max_examples=200, deadline=None)
@given(
    glitches=st.lists(st.lists(st.floats(-1e9, 1e9, allow_nan=False), max_size=2), min_size=30, max_size=30),
    start=st.floats(-1e6, 1e6, allow_nan=False),
)
def test_a_line_interleaved_with_glitches_is_taken_and_nothing_is_handed_back_from_the_other_side(
    glitches, start
):
    c = clock()
    for k in range(10):
        c.judge(k / RATE)
    assume(not -BACK - STEP - 60.0 <= start <= 10 / RATE + 60.0)
    good = [start + k / RATE for k in range(30)]
    verdicts = []
    for s, between in zip(good, glitches):
        last = c.last
        verdict, confirmation = c.judge(s)
        verdicts.append(verdict)
        if confirmation is not None:
            stamps = [t for t, _ in confirmation.held]
            assert confirmation.restart or all(t > last for t in stamps)
            assert stamps == sorted(stamps)
        for g in off_the_good_line(between, good[0], good[-1]):
            c.judge(g)
    first = verdicts.index(CONFIRMED) if CONFIRMED in verdicts else None
    assert first is not None and first < 3 * K
    assert verdicts[first + 1 :] == [ACCEPT] * (len(good) - first - 1)
