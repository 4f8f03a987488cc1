"""The simulator: trajectories, the tilted-scan caster against the sensor's and by hand,
occlusion, walls, determinism, and the shipped scenarios (seconds in all)."""

import math
import time

import numpy as np
import pytest

from ellipsemap.geometry import ellipse_to_child
from ellipsemap.sensor import LidarGeometry, angular_extent
from ellipsemap.sim import (
    FLOOR,
    MISS,
    WALL,
    Circle,
    Linear,
    Recording,
    Robot,
    SensorMount,
    SimObject,
    Simulation,
    Sinusoid,
    Static,
    Wall,
    World,
    list_scenarios,
    list_sweeps,
    load_scenario,
    run,
    sweep,
)

G = LidarGeometry()
DEG = math.pi / 180


def beam_at(angle_deg, g=G):
    i = int(round((math.radians(angle_deg) - g.angle_min) / g.angle_increment))
    assert abs(g.angles[i] - math.radians(angle_deg)) < 1e-12
    return i


def disc(id, x, y, r=0.3):
    return SimObject(id, r, r, Static((x, y)))


def tilted_robot(roll=0.0, pitch=0.0, yaw=0.0, z=1.0, xy=(0.0, 0.0)):
    """A robot held at a constant attitude (radians)."""
    return Robot(Static(xy, yaw), z, Sinusoid(offset=roll), Sinusoid(offset=pitch))


# --- trajectories -----------------------------------------------------------------------------

TRAJECTORIES = [
    Static((1.0, -2.0), psi=0.3, turn_rate=0.7),
    Linear((1.0, 2.0), (0.4, -0.3), psi=0.2, turn_rate=-0.1),
    Linear((1.0, 2.0), (0.0, 0.8), span=3.0, psi=math.pi / 2, orientation="path"),
    Circle((3.0, 0.0), 1.0, 2 * math.pi / 20, math.pi, psi=math.pi / 4),
    Circle((3.0, 1.0), 0.7, -0.5, 0.3, psi=0.1, turn_rate=0.2, orientation="path"),
]


@pytest.mark.parametrize("traj", TRAJECTORIES, ids=lambda t: type(t).__name__ + "/" + t.orientation)
def test_velocity_and_turn_rate_are_the_derivatives(traj):
    t = np.linspace(0.05, 29.95, 200)
    t = t[np.abs((t + 1.5) % 3.0 - 1.5) > 1e-3]  # away from a shuttle's turning points
    h = 1e-6
    v_fd = (traj.position(t + h) - traj.position(t - h)) / (2 * h)
    w_fd = (traj.psi_at(t + h) - traj.psi_at(t - h)) / (2 * h)
    assert np.allclose(traj.velocity(t), v_fd, atol=1e-7)
    assert np.allclose(traj.turn_rate_at(t), w_fd, atol=1e-7)
    p, v, psi, w = traj.state(t)
    assert p.shape == v.shape == (len(t), 2) and psi.shape == w.shape == (len(t),)


def test_trajectory_specifics():
    c = Circle((3.0, 0.0), 1.0, 2 * math.pi / 20, math.pi, psi=math.pi / 4)
    assert np.allclose(c.position([0.0, 5.0, 20.0]), [[2, 0], [3, -1], [2, 0]], atol=1e-12)
    assert np.allclose(c.psi_at([0.0, 7.0]), math.pi / 4) and np.allclose(c.turn_rate_at(3.0), 0.0)
    shuttle = Linear((0.0, -3.0), (0.0, 1.0), span=6.0, orientation="path", psi=math.pi / 2)
    assert np.allclose(shuttle.position([0.0, 6.0, 9.0, 12.0]), [[0, -3], [0, 3], [0, 0], [0, -3]])
    assert np.allclose(shuttle.velocity([1.0, 7.0]), [[0, 1], [0, -1]])
    # turning with its path: the body's x axis stays across the direction of motion
    assert np.allclose(np.cos(shuttle.psi_at([1.0, 7.0])), [-1, 1])
    path = Circle((0.0, 0.0), 2.0, 0.5, 0.0, orientation="path")
    v = path.velocity(np.linspace(0, 10, 7))
    assert np.allclose(
        np.arctan2(v[:, 1], v[:, 0]), np.angle(np.exp(1j * path.psi_at(np.linspace(0, 10, 7))))
    )
    assert np.allclose(path.turn_rate_at(1.0), 0.5)
    with pytest.raises(ValueError):
        Static((0, 0), orientation="path")
    robot = Robot(
        Circle((0.0, 0.0), 1.0, 0.2), 1.0, Sinusoid(0.05, 3.0), Sinusoid(0.04, 3.7, 1.0), Sinusoid(0.3, 12.0)
    )
    t, h = np.linspace(0.1, 20, 50), 1e-6
    fd = (robot.pose(t + h) - robot.pose(t - h)) / (2 * h)
    assert np.allclose(robot.twist(t), fd[:, [0, 1, 5]], atol=1e-7)


# --- casting ----------------------------------------------------------------------------------


def test_level_scan_equals_the_sensor_ray_caster():
    """Level robot: the scan is LidarGeometry.cast of the objects in the sensor frame (1e-12)."""
    objects = (
        SimObject(0, 0.35, 0.175, Circle((3.0, 0.5), 1.0, 0.31, 0.4, psi=0.8)),
        SimObject(1, 0.5, 0.2, Linear((5.0, -2.0), (-0.2, 0.3), psi=-0.4, turn_rate=0.3)),
        SimObject(2, 0.3, 0.3, Static((-2.0, 1.5))),
    )
    robots = [
        Robot(Static((0.5, -0.2), 0.3)),
        Robot(Linear((-1.0, 0.0), (0.3, 0.1), psi=-0.2, turn_rate=0.05)),
    ]
    for robot in robots:
        world = World(objects, robot=robot)
        rec = Simulation(world, seed=0).run(6.0, 5.0)
        for frame in rec:
            x, y, _, roll, pitch, yaw = frame.robot_pose
            assert roll == pitch == 0
            expected = G.cast(ellipse_to_child(world.ellipses(frame.stamp)[0], (x, y, yaw)))
            assert np.array_equal(np.isnan(frame.ranges_true), np.isnan(expected))
            assert np.nanmax(np.abs(frame.ranges_true - expected)) <= 1e-12
            assert np.isfinite(frame.ranges_true).sum() > 20
    # the paper's scene: the world is the sensor frame
    rec = run("paper", 5.0, noise_sd=0.0)
    for frame in rec[::10]:
        assert np.allclose(frame.ranges, G.cast(frame.ellipses), atol=1e-12, equal_nan=True)


def test_level_scan_with_a_mounted_sensor():
    mount = SensorMount((0.2, -0.1, 0.15), yaw=0.4)
    world = World(
        (SimObject(0, 0.4, 0.2, Static((3.0, 1.0), 0.5)),), robot=Robot(Static((1.0, 2.0), -0.7)), mount=mount
    )
    x, y, yaw = 1.0, 2.0, -0.7
    sx = x + math.cos(yaw) * 0.2 + math.sin(yaw) * 0.1
    sy = y + math.sin(yaw) * 0.2 - math.cos(yaw) * 0.1
    expected = G.cast(ellipse_to_child(world.ellipses(0.0)[0], (sx, sy, yaw + 0.4)))
    got = world.cast([0.0])[0][0]
    assert np.allclose(got, expected, atol=1e-12, equal_nan=True) and np.isfinite(got).sum() > 10
    assert mount.planar() == pytest.approx((0.2, -0.1, 0.4))


def test_tilted_ranges_are_longer_by_one_over_cos_elevation():
    theta = math.radians(10.0)
    objects = (disc(0, 4.0, 0.0, 0.5), disc(1, 0.0, 3.0, 0.5))
    ahead, left = beam_at(0.0), beam_at(90.0)
    # pitched nose down: the beam ahead dips by theta, the beam to the left stays level
    r = World(objects, robot=tilted_robot(pitch=theta)).cast([0.0])[0][0]
    assert r[ahead] == pytest.approx(3.5 / math.cos(theta), abs=1e-12)
    assert r[left] == pytest.approx(2.5, abs=1e-12)
    # rolled: the other way round
    r = World(objects, robot=tilted_robot(roll=theta)).cast([0.0])[0][0]
    assert r[ahead] == pytest.approx(3.5, abs=1e-12)
    assert r[left] == pytest.approx(2.5 / math.cos(theta), abs=1e-12)
    # the same tilt through the mount instead of the robot
    r = World(objects, mount=SensorMount(pitch=theta)).cast([0.0])[0][0]
    assert r[ahead] == pytest.approx(3.5 / math.cos(theta), abs=1e-12)


def brute_force_3d(origin, direction, ellipses, s_max=12.0):
    """First s > 0 with origin + s * direction inside an (infinite vertical) elliptical cylinder:
    a fine march along the 3D ray, then bisection. NaN when none."""
    s = np.linspace(1e-6, s_max, 24001)
    pts = origin[None, :2] + s[:, None] * direction[None, :2]
    inside = np.zeros(len(s), bool)
    for tx, ty, psi, rx, ry in ellipses:
        c, sn = math.cos(psi), math.sin(psi)
        u = (pts[:, 0] - tx) * c + (pts[:, 1] - ty) * sn
        v = -(pts[:, 0] - tx) * sn + (pts[:, 1] - ty) * c
        inside |= (u / rx) ** 2 + (v / ry) ** 2 <= 1
    if not inside.any():
        return math.nan
    k = int(np.argmax(inside))
    lo, hi = s[k - 1], s[k]

    def f(x):
        p = origin[:2] + x * direction[:2]
        return (
            min(
                ((p[0] - tx) * math.cos(psi) + (p[1] - ty) * math.sin(psi)) ** 2 / rx**2
                + (-(p[0] - tx) * math.sin(psi) + (p[1] - ty) * math.cos(psi)) ** 2 / ry**2
                for tx, ty, psi, rx, ry in ellipses
            )
            - 1
        )

    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if f(mid) <= 0 else (mid, hi)
    return (lo + hi) / 2


def test_tilted_scan_against_a_3d_brute_force():
    rng = np.random.default_rng(3)
    objects = (
        SimObject(0, 0.5, 0.25, Static((3.0, 0.5), 0.7)),
        SimObject(1, 0.4, 0.3, Static((-1.0, 2.5), -0.3)),
        SimObject(2, 0.6, 0.2, Static((2.0, -2.5), 1.2)),
    )
    robot = tilted_robot(roll=0.15, pitch=-0.2, yaw=0.4, xy=(0.2, -0.1))
    world = World(objects, robot=robot, mount=SensorMount((0.1, 0.05, -0.1), 0.05, 0.02, 0.3))
    r = world.cast([0.0])[0][0]
    r_ws, p_ws = world.sensor_poses([0.0])
    e = world.ellipses(0.0)[0]
    hit = np.flatnonzero(np.isfinite(r))
    beams = np.concatenate([rng.choice(hit, 25, replace=False), rng.choice(G.n_beams, 15, replace=False)])
    for i in beams:
        d = r_ws[0] @ np.array([math.cos(G.angles[i]), math.sin(G.angles[i]), 0.0])
        ref = brute_force_3d(p_ws[0], d, e)
        if math.isnan(ref):
            assert math.isnan(r[i])
        else:
            assert r[i] == pytest.approx(ref, abs=1e-9)


def test_culled_cast_equals_dense_cast():
    """The beam cull (bounding circles, searchsorted) changes nothing, for odd geometries too,
    and for a sensor inside an object (a beam from inside hits the far wall)."""
    room = SimObject(9, 12.0, 8.0, Static((1.0, 0.5), 0.2))
    worlds = [
        load_scenario("multi_moving").world,
        load_scenario(
            "multi_moving", geometry=LidarGeometry(math.radians(100), math.radians(0.5), 720)
        ).world,
        load_scenario("multi", geometry=LidarGeometry(math.radians(-700), math.radians(1.0), 300)).world,
        World(
            (room, disc(1, 3.0, 0.0)),
            robot=Robot(Circle((0, 0), 1.0, 0.3), 1.0, Sinusoid(0.1, 2.0)),
            geometry=LidarGeometry(range_max=30.0),
        ),
    ]
    t = np.linspace(0.0, 30.0, 40)
    for world in worlds:
        a, oa = world.cast(t)
        b, ob = world.cast(t, dense=True)
        assert np.array_equal(a, b, equal_nan=True) and np.array_equal(oa, ob)
        assert (oa >= 0).sum() > 200
    assert (worlds[-1].cast(t)[1] == 9).mean() > 0.5


def test_occlusion_nearer_object_hides_farther_one():
    near, far = disc(0, 2.0, 0.0, 0.3), disc(1, 5.0, 0.0, 0.3)
    both = World((near, far)).cast([0.0])[1][0]
    alone = World((far,)).cast([0.0])[1][0]
    assert (both == 0).sum() > 0 and (both == 1).sum() == 0
    assert (alone == 1).sum() > 0
    # partly: shifted sideways, the far one shows only beside the near one
    r, owner = World((near, disc(1, 5.0, 0.5, 0.3))).cast([0.0])
    seen = np.flatnonzero(owner[0] == 1)
    assert 0 < len(seen) < (World((disc(1, 5.0, 0.5, 0.3),)).cast([0.0])[1][0] == 1).sum()
    assert np.all(r[0][seen] > 4.0) and np.all(r[0][owner[0] == 0] < 2.5)


def test_walls_are_cast_and_occluded():
    wall = Wall((5.0, -5.0), (5.0, 5.0))
    r, owner = World(walls=(wall,)).cast([0.0])
    a = G.angles
    on = np.abs(a) < math.atan2(5.0, 5.0) - 1e-9
    assert np.allclose(r[0][on], 5.0 / np.cos(a[on]), atol=1e-12)
    assert np.all(owner[0][on] == WALL) and np.all(np.isnan(r[0][np.abs(a) > math.pi / 4 + 1e-9]))
    # an object in front of the wall hides it; the wall behind does not hide the object
    r, owner = World((disc(0, 3.0, 0.0, 0.5),), (wall,)).cast([0.0])
    assert owner[0][beam_at(0.0)] == 0 and r[0][beam_at(0.0)] == pytest.approx(2.5)
    assert owner[0][beam_at(30.0)] == WALL
    # tilted: the wall is farther by 1 / cos(elevation) too
    r, _ = World(walls=(wall,), robot=tilted_robot(pitch=0.1)).cast([0.0])
    assert r[0][beam_at(0.0)] == pytest.approx(5.0 / math.cos(0.1), abs=1e-12)
    # the room scene sees walls all round
    rec = run("room", 2.0)
    assert np.all(rec.owner != MISS) and (rec.owner == WALL).mean() > 0.5


def test_floor():
    world = World(robot=tilted_robot(pitch=math.radians(10.0), z=1.0), floor=True)
    r, owner = world.cast([0.0])
    assert r[0][beam_at(0.0)] == pytest.approx(1.0 / math.sin(math.radians(10.0)), abs=1e-12)
    assert owner[0][beam_at(0.0)] == FLOOR and np.isnan(r[0][beam_at(-90.0)])


# --- the simulation ---------------------------------------------------------------------------


def test_frames_carry_truth_and_noise():
    rec = run("paper", 10.0)
    assert len(rec) == 200 and rec.ranges.shape == (200, G.n_beams) and rec.robot_pose.shape == (200, 6)
    assert rec.stamps[1] - rec.stamps[0] == pytest.approx(0.05)
    f = rec[40]
    (obj,) = f.objects()
    traj = load_scenario("paper").world.objects[0].trajectory
    assert obj.id == 0 and obj.rx == 0.35 and obj.ry == 0.175
    assert np.allclose(obj.t, traj.position(f.stamp)) and np.allclose(obj.v, traj.velocity(f.stamp))
    assert obj.psi == pytest.approx(math.pi / 4) and obj.w == 0.0
    d = rec.ranges - rec.ranges_true
    assert np.nanstd(d) == pytest.approx(0.01, rel=0.1) and abs(np.nanmean(d)) < 1e-3
    assert np.all(rec.n_hits[:, 0] == (rec.owner == 0).sum(1))
    assert np.array_equal(np.isfinite(rec.ranges_true), rec.owner >= 0)
    assert load_scenario("table6/psi=90").world.truth([0.0])[0, 0, 4] == pytest.approx(math.pi / 2)


def test_deterministic_for_a_seed_and_any_batch():
    sc = load_scenario("multi")
    a = Simulation(sc, seed=5, batch=128).run(3.0)
    b = Simulation(sc, seed=5, batch=7).run(3.0)
    c = Simulation(sc, seed=6).run(3.0)
    assert np.array_equal(a.ranges, b.ranges, equal_nan=True)
    assert np.array_equal(a.truth, b.truth) and np.array_equal(a.owner, b.owner)
    assert not np.array_equal(a.ranges, c.ranges, equal_nan=True)
    assert np.array_equal(a.ranges_true, c.ranges_true, equal_nan=True)
    frames = list(Simulation(sc, seed=5, batch=16).frames(3.0))
    assert len(frames) == len(a) and all(fr.index == k for k, fr in enumerate(frames))
    assert np.array_equal(np.stack([fr.ranges for fr in frames]), a.ranges, equal_nan=True)


def test_recording_round_trip(tmp_path):
    rec = run("room", 1.0)
    rec.save(tmp_path / "rec.npz")
    back = Recording.load(tmp_path / "rec.npz")
    assert back.geometry == rec.geometry and back.names == rec.names
    for k in ("stamps", "ranges", "ranges_true", "robot_pose", "ids", "truth", "owner"):
        assert np.array_equal(getattr(back, k), getattr(rec, k), equal_nan=True)


def test_from_config():
    cfg = {
        "seed": 3,
        "sensor": {
            "angle_min_deg": -135.0,
            "angle_increment_deg": 0.5,
            "n_beams": 541,
            "range_min": 0.1,
            "range_max": 10.0,
        },
        "sim": {
            "scenario": "table8/ratio=4",
            "duration": 2.0,
            "rate_hz": 10.0,
            "noise_sd": 0.0,
            "seed": None,
            "batch": 8,
        },
    }
    sim = Simulation.from_config(cfg)
    rec = sim.run()
    assert sim.seed == 3 and len(rec) == 20 and rec.ranges.shape[1] == 541
    assert np.array_equal(rec.ranges, rec.ranges_true, equal_nan=True)
    assert rec.truth[0, 0, 7] == pytest.approx(0.35 / 4)


def test_speed_of_a_minute_of_the_multi_object_scene():
    sim = Simulation(load_scenario("multi"))
    t = time.perf_counter()
    rec = sim.run(60.0, 20.0)
    assert len(rec) == 1200 and len(rec.ids) >= 5
    assert time.perf_counter() - t < 5.0


# --- scenarios --------------------------------------------------------------------------------

PAPER = ["paper"] + [n for names in list_sweeps().values() for n in names]


def test_scenario_names():
    names = list_scenarios()
    for n in (
        "paper",
        "multi",
        "multi_moving",
        "room",
        "table6/psi=45",
        "table6/psi=-90",
        "table7/rx=0.1",
        "table7/rx=0.35",
        "table8/ratio=5",
        "table9/trajectory=3",
    ):
        assert n in names
    assert len(list_sweeps()["table6"]) == 9 and len(list_sweeps()["table7"]) == 6
    assert len(list_sweeps()["table8"]) == 5 and len(list_sweeps()["table9"]) == 3
    table8 = sweep("table8")
    assert [round(s.world.objects[0].ry, 4) for s in table8] == [0.35, 0.175, 0.1167, 0.0875, 0.07]
    base = load_scenario("paper").world
    for name in ("table6/psi=45", "table7/rx=0.35", "table8/ratio=2", "table9/trajectory=1"):
        assert load_scenario(name).world == base
    assert load_scenario("table7/rx=0.25").world.objects[0].ry == 0.125  # any value, not just the table's
    alias = load_scenario("table6/psi:-60.0")  # ':' for '=' (Hydra overrides)
    assert alias.name == "table6/psi=-60" and alias.world == load_scenario("table6/psi=-60").world
    assert load_scenario("paper", overrides={"noise_sd": 0.0}).world.noise_sd == 0.0
    with pytest.raises(KeyError):
        load_scenario("table6/rx=0.3")
    with pytest.raises(KeyError):
        load_scenario("nope")
    with pytest.raises(ValueError):
        load_scenario({"objects": [{"rx": 0.3, "ry": 0.2, "colour": "red"}]})


@pytest.mark.parametrize("name", PAPER)
def test_paper_scenarios_keep_the_object_in_view(name):
    """The whole run: the object wholly inside the field of view and the range window, seen by
    enough beams every scan."""
    sc = load_scenario(name)
    sim = Simulation(sc)
    t = sim.stamps()
    assert sc.duration == 60.0 and sc.rate_hz == 20.0 and len(sc.world.objects) == 1
    local = sc.world.objects_in_level_frames(t)[:, 0]
    lo, hi = angular_extent(local)
    g = sc.world.geometry
    assert np.all(np.isfinite(lo)) and lo.min() > g.angle_min and hi.max() < g.angle_max
    th = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    tx, ty, psi, rx, ry = (local[:, k, None] for k in range(5))
    x = tx + rx * np.cos(th) * np.cos(psi) - ry * np.sin(th) * np.sin(psi)
    y = ty + rx * np.cos(th) * np.sin(psi) + ry * np.sin(th) * np.cos(psi)
    dist = np.hypot(x, y)
    assert dist.min() > g.range_min and dist.max() < g.range_max
    _, owner = sc.world.cast(t[::8])
    assert (owner == 0).sum(1).min() >= 4


@pytest.mark.parametrize("name", ["multi", "multi_moving", "room", "half_hidden", "crowded"])
def test_multi_object_scenes(name):
    """Objects never overlap nor enclose the robot, all stay in range and view, and most are
    hidden behind another for a while."""
    sc = load_scenario(name)
    w = sc.world
    t = Simulation(sc).stamps()[::4]
    e = w.ellipses(t)
    th = np.linspace(0, 2 * np.pi, 180, endpoint=False)

    def implicit(px, py, ell):
        c, s = np.cos(ell[..., 2, None]), np.sin(ell[..., 2, None])
        u = (px - ell[..., 0, None]) * c + (py - ell[..., 1, None]) * s
        v = -(px - ell[..., 0, None]) * s + (py - ell[..., 1, None]) * c
        return (u / ell[..., 3, None]) ** 2 + (v / ell[..., 4, None]) ** 2

    for i in range(e.shape[1]):
        ei = e[:, i]
        c, s = np.cos(ei[:, 2, None]), np.sin(ei[:, 2, None])
        px = ei[:, 0, None] + ei[:, 3, None] * np.cos(th) * c - ei[:, 4, None] * np.sin(th) * s
        py = ei[:, 1, None] + ei[:, 3, None] * np.cos(th) * s + ei[:, 4, None] * np.sin(th) * c
        for j in range(e.shape[1]):
            if i != j:
                assert implicit(px, py, e[:, j]).min() > 1.0
    local = w.objects_in_level_frames(t)
    assert np.all(np.hypot(local[..., 0], local[..., 1]) > local[..., 3] + 0.3)
    lo, hi = angular_extent(local)
    assert np.all(np.isfinite(lo)) and lo.min() > w.geometry.angle_min and hi.max() < w.geometry.angle_max
    assert np.all(np.hypot(local[..., 0], local[..., 1]) + local[..., 3] < w.geometry.range_max)
    _, owner = w.cast(t)
    full = (owner[:, None, :] == w.ids[None, :, None]).sum(-1)
    alone = np.stack(
        [
            (World((o,), robot=w.robot, geometry=w.geometry, mount=w.mount).cast(t)[1] == o.id).sum(-1)
            for o in w.objects
        ],
        axis=1,
    )
    assert alone.min() >= 5  # each object alone is always seen
    occluded = (full < alone).any(axis=0)
    if name == "half_hidden":  # occluders in front, the rest behind them
        assert occluded.sum() == 4
        return
    if name == "crowded":  # touching neighbours cut each other off; the crossing walker hides the pair
        names = [o.name for o in w.objects]
        assert occluded[names.index("walker_pair_a")] and occluded[names.index("walker_pair_b")]
        assert occluded.sum() >= 5
        return
    assert occluded.sum() >= len(w.objects) - 1  # all but the nearest walker get hidden
    if name != "room":
        assert ((full == 0) & (alone > 0)).any(axis=0).sum() >= 3  # some wholly, for a while


def test_the_crowded_scene_has_the_touching_pairs_it_promises():
    """Crate and barrel 2 cm apart, the standing three 4 cm apart, the walking pair 3 cm apart
    (outline to outline, the least over the run), and nothing else that close."""
    sc = load_scenario("crowded")
    e = sc.world.ellipses(Simulation(sc).stamps()[::10])
    th = np.linspace(0, 2 * np.pi, 720, endpoint=False)

    def outline(ell):
        c, s = np.cos(ell[:, 2, None]), np.sin(ell[:, 2, None])
        x = ell[:, 0, None] + ell[:, 3, None] * np.cos(th) * c - ell[:, 4, None] * np.sin(th) * s
        y = ell[:, 1, None] + ell[:, 3, None] * np.cos(th) * s + ell[:, 4, None] * np.sin(th) * c
        return np.stack([x, y], -1)

    pts = [outline(e[:, i]) for i in range(e.shape[1])]
    gap = {}
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            d = np.linalg.norm(pts[i][:, :, None] - pts[j][:, None, :], axis=-1)
            gap[(i, j)] = float(d.min())
    promised = {(0, 1): 0.02, (2, 3): 0.04, (3, 4): 0.04, (5, 6): 0.03}
    for pair, want in promised.items():
        assert gap[pair] == pytest.approx(want, abs=3e-3), pair
    assert min(v for k, v in gap.items() if k not in promised) > 0.1


def test_the_half_hidden_scene_hides_what_it_promises():
    """Each static object behind an occluder shows a share of itself for the whole run: about a
    tenth, a third and a half hidden; never wholly hidden, always at least 5 returns."""
    sc = load_scenario("half_hidden")
    w = sc.world
    t = Simulation(sc).stamps()[::10]
    _, owner = w.cast(t)
    names = {o.name: o for o in w.objects}
    for name, (lo, hi) in {
        "person_behind_barrel": (0.05, 0.15),
        "box_behind_pillar": (0.25, 0.4),
        "person_behind_crate": (0.4, 0.6),
    }.items():
        o = names[name]
        alone = (World((o,), robot=w.robot, geometry=w.geometry, mount=w.mount).cast(t)[1] == o.id).sum(-1)
        seen = (owner == o.id).sum(-1)
        hidden = 1 - seen / alone
        assert lo <= hidden.min() and hidden.max() <= hi, (name, hidden.min(), hidden.max())
        assert seen.min() >= 5


def test_extreme_tilt_falls_back_to_the_dense_cast():
    """Tilted near 90 deg a beam's horizontal bearing may turn by more than 90 deg: no cull, and
    the ranges still match the 3D brute force."""
    objects = (
        SimObject(0, 0.5, 0.25, Static((1.0, 0.5), 0.7)),
        SimObject(1, 0.4, 0.3, Static((-1.0, 1.0), -0.3)),
    )
    world = World(
        objects, robot=tilted_robot(roll=1.3, pitch=1.2, yaw=0.2), mount=SensorMount(roll=0.3, pitch=-0.2)
    )
    beams = world.level_frames([0.0])
    assert not beams.upright.all()
    r = world.cast([0.0])[0][0]
    assert np.array_equal(r, world.cast([0.0], dense=True)[0][0], equal_nan=True)
    r_ws, p_ws = world.sensor_poses([0.0])
    e = world.ellipses(0.0)[0]
    hit = np.flatnonzero(np.isfinite(r))
    assert len(hit) > 10
    for i in hit[:: max(1, len(hit) // 10)]:
        d = r_ws[0] @ np.array([math.cos(G.angles[i]), math.sin(G.angles[i]), 0.0])
        assert r[i] == pytest.approx(brute_force_3d(p_ws[0], d, e, s_max=12.0), abs=1e-9)
