"""Unusable inputs to ``ellipsemap replay``: a numeric option it cannot use is refused with exit 2
and one ``error:`` line; a CARMEN line whose counts do not fit it is a ``bad_line``, never a scan
(a wrong count would otherwise read the pose and stamp from the ranges)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ellipsemap.runtime.replay import carmen_geometry, open_recording, replay_main, synth

WORLD = [[2.5, 0.5, 0.2, 0.3, 0.2]]


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    frames = synth.scans([(0.05 * k, 0.0, 0.0) for k in range(3)], WORLD, geometry=carmen_geometry(180))
    return synth.write_carmen_log(tmp_path_factory.mktemp("log") / "good.log", frames)


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


# --- numeric options ---------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "1e999", "0", "-1", "-0.0"])
def test_cli_refuses_an_unusable_period(log, capsys, value):
    assert replay_main([str(log), "--classical", "direct", f"--period={value}"]) == 2
    line = one_error_line(capsys)
    assert "--period" in line and "finite" in line and "> 0" in line, line


@pytest.mark.parametrize("value", ["0", "-1"])
def test_cli_refuses_an_unusable_max_scans(log, capsys, value):
    assert replay_main([str(log), "--classical", "direct", f"--max-scans={value}"]) == 2
    line = one_error_line(capsys)
    assert "--max-scans" in line and "> 0" in line, line


def test_cli_period_inf_subprocess_exit_2_no_traceback(log):
    proc = subprocess.run(
        [sys.executable, "-m", "ellipsemap.runtime.replay.cli", str(log), "--classical", "direct"]
        + ["--period", "inf"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=Path(__file__).parent,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --period inf"), proc.stderr


# --- CARMEN lines whose counts do not fit ------------------------------------------------------
def flaser(n: int | str, ranges: int, tail: str = "1.5 -2.0 0.25 1.4 -2.1 0.2 1234.5 host 1234.6") -> str:
    return f"FLASER {n} {' '.join(['81.83'] * ranges)} {tail}".rstrip()


RL1_HEAD = "ROBOTLASER1 0 -1.5708 3.1416 0.0175 81.83 0.01 0"
RL1_TAIL = "1.0 2.0 0.5 1.1 2.1 0.6 0.0 0.0 0.3 0.3 0 99.5 host 99.6"


def rl1(n: int | str, ranges: int, n_rem: int | str, rems: int, tail: str = RL1_TAIL) -> str:
    r, m = " ".join(["81.83"] * ranges), " ".join(["0.5"] * rems)
    return " ".join(x for x in (RL1_HEAD, str(n), r, str(n_rem), m, tail) if x)


MALFORMED = {
    "rl1_negative_remission_count": rl1(20, 20, -14, 0),
    "rl1_remission_count_past_the_end": rl1(20, 20, 500, 0),
    "rl1_remission_count_too_small": rl1(20, 20, 1, 3),
    "rl1_remission_count_too_large": rl1(20, 20, 3, 1),
    "rl1_non_integer_remission_count": rl1(20, 20, "2.5", 2),
    "rl1_non_numeric_remission": rl1(20, 20, 2, 0, tail="x y " + RL1_TAIL),
    "rl1_non_numeric_header": rl1(20, 20, 0, 0).replace(" 81.83 0.01 0 ", " 81.83 acc 0 ", 1),
    "rl1_negative_reading_count": rl1(-5, 5, 0, 0),
    "rl1_reading_count_past_the_end": rl1(500, 20, 0, 0),
    "rl1_reading_count_too_small": rl1(18, 20, 0, 0),
    "rl1_non_integer_reading_count": rl1("20.0", 20, 0, 0),
    "rl1_underscored_reading_count": rl1("2_0", 20, 0, 0),
    "rl1_no_remission_count": rl1(20, 20, "", 0, tail=""),
    "rl1_too_few_fields": rl1(20, 20, 0, 0, tail="1.0 2.0 0.5 1.1 2.1 0.6 0.0 0.0 0.3"),
    "rl1_too_many_fields": rl1(20, 20, 0, 0, tail=RL1_TAIL + " 7 8"),
    "rl1_header_only": RL1_HEAD,
    "flaser_negative_reading_count": flaser(-180, 180),
    "flaser_reading_count_past_the_end": flaser(500, 180),
    "flaser_reading_count_too_small": flaser(170, 180),
    "flaser_non_integer_reading_count": flaser("180.0", 180),
    "flaser_underscored_reading_count": flaser("1_80", 180),
    "flaser_too_few_fields": flaser(180, 180, tail="1.5 -2.0 0.25 1.4 -2.1"),
    "flaser_too_many_fields": flaser(180, 180, tail="1.5 -2.0 0.25 1.4 -2.1 0.2 1234.5 host 1234.6 9"),
    "flaser_no_count": "FLASER",
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_carmen_line_whose_counts_do_not_fit_is_a_bad_line(tmp_path, case):
    good = flaser(180, 180)
    path = tmp_path / "one_bad.log"
    path.write_text(f"{good}\n{MALFORMED[case]}\n{good}\n")
    rec = open_recording(path)
    frames = list(rec.frames())
    assert len(frames) == 2 and all(f.pose == (1.5, -2.0, 0.25) for f in frames), [f.pose for f in frames]
    assert rec.counts.bad == {"bad_line": 1} and rec.counts.frames_read == 3
    assert rec.counts.bad_examples["bad_line"].startswith("line 2: "), rec.counts.bad_examples


def test_carmen_lines_that_fit_are_read(tmp_path):
    """The counts anchor the layout: remissions are skipped, host and logger stamp may be missing."""
    lines = [
        rl1(20, 20, 20, 20),
        rl1(20, 20, 0, 0, tail="1.0 2.0 0.5 1.1 2.1 0.6 0.0 0.0 0.3 0.3 0 99.5"),
        flaser(180, 180, tail="1.5 -2.0 0.25 1.4 -2.1 0.2 1234.5"),
        flaser(180, 180, tail="1.5 -2.0 0.25 1.4 -2.1 0.2 1234.5 host"),
    ]
    path = tmp_path / "fit.log"
    path.write_text("\n".join(lines) + "\n")
    rec = open_recording(path)
    frames = list(rec.frames())
    assert rec.counts.bad == {} and len(frames) == 4
    assert [f.pose for f in frames] == [(1.0, 2.0, 0.5)] * 2 + [(1.5, -2.0, 0.25)] * 2
    assert [f.stamp for f in frames] == [99.5, 99.5, 1234.5, 1234.5]
    assert [f.geometry.n_beams for f in frames] == [20, 20, 180, 180]
    assert all(np.isnan(f.ranges).all() for f in frames)  # 81.83 m: no return
