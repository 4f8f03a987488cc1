"""`ellipsemap bench` (ellipsemap.sim.throughput.bench_main): scenes, the four timed stages, the JSON."""

import json

import numpy as np
import pytest

from ellipsemap.sim.throughput import bench_main, scene, simulate


@pytest.mark.parametrize("n", [1, 10])
def test_every_object_of_a_scene_is_in_view_in_every_scan(n):
    rec = simulate(n, 60)
    assert len(rec) == 60 and len(rec.ids) == n
    assert (rec.n_hits >= 5).all(), rec.n_hits.min(axis=0)
    assert len({o["name"] for o in scene(n)["objects"]}) == n


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    from ellipsemap.sim.throughput import untrained_model

    return untrained_model(tmp_path_factory.mktemp("bench"))


def test_bench_times_the_runtime_beside_its_parts(model, tmp_path, capsys):
    out = tmp_path / "bench.json"
    rc = bench_main(
        [
            "--model",
            str(model),
            "--objects",
            "1",
            "3",
            "--scans",
            "12",
            "--warmup",
            "3",
            "--threads",
            "1",
            "--json",
            str(out),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    for stage in ("end to end", "front end", "detector", "onnxruntime", "scans/s"):
        assert stage in text
    res = json.loads(out.read_text())
    assert [s["objects"] for s in res["scenes"]] == [1, 3] and res["threads"] == 1
    for sc in res["scenes"]:
        assert sc["segments_per_scan_mean"] == pytest.approx(sc["objects"], abs=0.5)
        rows = {r["stage"]: r for r in sc["rows"]}
        assert list(rows) == ["end to end", "front end", "detector", "onnxruntime"]
        for r in rows.values():
            assert r["scans"] == 12 and r["scans_per_s"] > 0
            assert r["ms_mean"] == pytest.approx(1e3 / r["scans_per_s"])
            assert r["ms_p50"] <= r["ms_p95"] <= r["ms_max"]
        assert rows["onnxruntime"]["x_baseline"] == 1.0
        assert rows["end to end"]["ms_mean"] > rows["detector"]["ms_mean"]  # the net is part of it
    assert res["target"]["objects"] == 3 and res["target"]["wanted"] == 200.0


def test_check_fails_when_the_target_is_missed(model, capsys):
    args = ["--model", str(model), "--objects", "1", "--scans", "5", "--warmup", "1", "--threads", "1"]
    assert bench_main([*args, "--check", "--target", "1e9"]) == 1
    assert "misses" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["--model", "/no/such.onnx"],
        ["--scans", "0"],
        ["--threads", "-1"],
        ["--block", "0"],
        ["--target", "nan"],
        ["--target", "inf"],
        ["--target", "-5"],
        ["--objects", "-3"],
        ["--objects", "1", "0"],
    ],
)
def test_bad_options_exit_2(argv, capsys):
    assert bench_main(argv) == 2
    assert "error" in capsys.readouterr().err


def test_scene_objects_keep_apart():
    objs = scene(10)["objects"]
    xy = np.array(
        [
            o["trajectory"].get("position") or o["trajectory"].get("start") or o["trajectory"]["centre"]
            for o in objs
        ]
    )
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) + np.eye(len(xy)) * 99
    assert d.min() > 1.5


def test_benches_take_turns_a_block_of_scans_at_a_time(model):
    from ellipsemap.sim.throughput import SceneBench, bench_interleaved

    benches = [SceneBench(model, n, n_scans=5, warmup=1, threads=1) for n in (1, 3)]
    order = []
    for b in benches:
        run = b.run
        b.run = lambda lo, hi, b=b, run=run: (order.append((b.n_objects, lo, hi)), run(lo, hi))
    results = bench_interleaved(benches, block=2)
    assert order == [(1, 0, 2), (3, 0, 2), (1, 2, 4), (3, 2, 4), (1, 4, 5), (3, 4, 5)]
    for res, n in zip(results, (1, 3)):
        assert res["objects"] == n and res["segments_per_scan_mean"] == pytest.approx(n, abs=0.5)
        assert [r["scans"] for r in res["rows"]] == [5, 5, 5, 5]
        # the warm-up and every timed scan once: none skipped as a repeat
        assert res["scans_processed"] == 1 + 5 and res["scans_skipped"] == 0
    with pytest.raises(ValueError, match="block"):
        bench_interleaved(benches, block=0)


def test_benches_in_turn_time_the_same_scans_and_a_bench_reports_only_what_it_timed(model):
    from ellipsemap.sim.throughput import SceneBench, bench_interleaved

    assert bench_interleaved([], block=5) == []
    short, long = (SceneBench(model, 1, n_scans=n, warmup=1, threads=1) for n in (2, 3))
    with pytest.raises(ValueError, match="same number of scans"):
        bench_interleaved([short, long], block=5)
    with pytest.raises(ValueError, match="no scan timed"):
        short.result()


def test_a_one_pass_model_is_timed_on_the_level_scan_against_its_own_engine(tmp_path):
    from helpers.onnx_models import circles_model

    from ellipsemap.sim.throughput import SceneBench, bench_interleaved

    bench = SceneBench(circles_model(tmp_path, radius=0.06), 3, n_scans=4, warmup=1, threads=1)
    assert not bench.cut and bench.engine is bench.sa.detector.engine
    assert all(x.shape == (1, bench.sa.detector.geometry.n_beams) for x in bench.inputs)  # whole scans
    res = bench_interleaved([bench], block=3)[0]
    assert [r["scans"] for r in res["rows"]] == [4, 4, 4, 4] and res["scans_skipped"] == 0
    assert res["segments_per_scan_mean"] == 0  # no segmentation on this path
