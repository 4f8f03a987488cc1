"""Fuzz: bytes of a small bag and a small log mutated at random never raise anything but
ReplayError (and a replay that returns has counts that add up)."""

import math
import tempfile
from pathlib import Path

import pytest

pytest.importorskip("rosbags")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from ellipsemap.runtime import SituationAwareness  # noqa: E402
from ellipsemap.runtime.replay import ReplayError, carmen_geometry, replay, synth  # noqa: E402
from ellipsemap.sensor import LidarGeometry  # noqa: E402

SMALL = LidarGeometry(
    angle_min=-math.pi / 2, angle_increment=math.radians(4.5), n_beams=41, range_min=0.05, range_max=8.0
)
WORLD = [[2.0, 0.3, 0.2, 0.3, 0.2]]
POSES = [(0.05 * k, 0.0, 0.0) for k in range(3)]


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    d = tmp_path_factory.mktemp("seeds")
    frames = synth.scans(POSES, WORLD, geometry=SMALL)
    cframes = synth.scans(POSES, WORLD, geometry=carmen_geometry(19))
    return {
        "bag": synth.write_ros1_bag(d / "small.bag", frames, pose="odometry").read_bytes(),
        "log": synth.write_carmen_log(d / "small.log", cframes).read_bytes(),
        "log.gz": synth.write_carmen_log(d / "small.log.gz", cframes, gz=True).read_bytes(),
    }


mutations = st.lists(
    st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=8
)
cuts = st.one_of(st.none(), st.floats(0, 1))


def mutate(data: bytes, edits, cut) -> bytes:
    b = bytearray(data)
    for where, value in edits:
        b[int(where * len(b))] = value
    if cut is not None:
        b = b[: int(cut * len(b))]
    return bytes(b)


def run(data: bytes, suffix: str):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"fuzz.{suffix}"
        path.write_bytes(data)
        try:
            s = replay(
                path,
                SituationAwareness.with_classical("direct"),
                max_scans=10,
                out_jsonl=Path(d) / "out.jsonl",
            )
        except ReplayError as err:
            assert str(err).startswith(str(path)) and "\n" not in str(err)
            return
        assert s.consistent(), s
        assert s.scans_read <= 10


FUZZ = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture], database=None
)


@FUZZ
@given(edits=mutations, cut=cuts)
def test_fuzz_bag(seeds, edits, cut):
    run(mutate(seeds["bag"], edits, cut), "bag")


@FUZZ
@given(edits=mutations, cut=cuts)
def test_fuzz_bag_header_and_index(seeds, edits, cut):
    """The same, with the edits in the first and last 600 bytes (headers, connections, index)."""
    data = seeds["bag"]
    n = len(data)
    edits = [((w * 600) / n if w < 0.5 else (n - 600 + (w - 0.5) * 1200) / n, v) for w, v in edits]
    run(mutate(data, [(min(w, 0.999999), v) for w, v in edits], cut), "bag")


@FUZZ
@given(edits=mutations, cut=cuts)
def test_fuzz_log(seeds, edits, cut):
    run(mutate(seeds["log"], edits, cut), "log")


@FUZZ
@given(edits=mutations, cut=cuts)
def test_fuzz_log_gz(seeds, edits, cut):
    run(mutate(seeds["log.gz"], edits, cut), "log.gz")
