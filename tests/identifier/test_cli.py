"""`screwrail identify FILE.csv [--json]`: parsing, output, and every bad-input case."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

import se3
from services.identifier import cli
from services.identifier.synthetic import (
    BENCH_NOISE,
    compliant_demonstration,
    make_truth,
    synthesize,
)

REPO = Path(__file__).resolve().parents[2]
JSON_KEYS = {
    "type", "axis", "point", "pitch", "lead", "radius", "T0", "line", "lambda_bar", "med",
    "samples_used", "uncertainty",
}
HEADER = "t,x,y,z,qx,qy,qz,qw,fx,fy,fz,mx,my,mz"


def door_rows(n: int = 200) -> list[list[float]]:
    truth = make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(40))
    demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(0), n=n)
    p, q = se3.pq_from_pose(demo.poses)
    return [[float(t), *pi, *qi, *fi] for t, pi, qi, fi in zip(demo.t, p, q, demo.wrenches,
                                                                 strict=True)]


def write(tmp_path: Path, rows: Sequence[Sequence[object]], header: str = HEADER) -> Path:
    path = tmp_path / "demo.csv"
    body = "\n".join(",".join(str(v) for v in r) for r in rows)
    path.write_text(header + "\n" + body + "\n", encoding="utf-8")
    return path


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    parser = argparse.ArgumentParser(prog="screwrail")
    cli.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    code = args.handler(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_output_has_the_issue_keys(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(["identify", str(write(tmp_path, door_rows())), "--json"], capsys)
    assert code == 0 and err == ""
    obj = json.loads(out)
    assert set(obj) >= JSON_KEYS
    assert obj["type"] == "revolute"
    assert np.rad2deg(np.arccos(np.dot(obj["axis"], [0, 0, 1]))) < 0.5
    assert obj["pitch"] == 0.0 and obj["lead"] == 0.0
    assert abs(obj["radius"] - 0.3) < 2e-3
    assert set(obj["T0"]) == {"position", "quaternion_xyzw"} and len(obj["line"]) == 6
    assert set(obj["uncertainty"]) >= {"axis_deg", "radius_m", "pitch_m_per_rad"}
    assert obj["samples_used"] + obj["samples_rejected"] == 200
    # noise estimated from the file: the synthetic door has 0.5 mm / 0.2 deg per axis (plus
    # 10 % excursion bursts, which the robust estimate ignores)
    assert 0.3e-3 < obj["noise"]["position_m"] < 0.8e-3
    assert 0.12 < obj["noise"]["orientation_deg"] < 0.32


def test_text_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["identify", str(write(tmp_path, door_rows()))], capsys)
    assert code == 0 and "revolute" in out and "radius" in out and "mm/rad" in out


def test_wrench_optional_extra_columns_ignored_any_order(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = [[r[7], "x", *r[:7]] for r in door_rows()]  # qw first, a text column, no wrench
    path = write(tmp_path, rows, "qw,note,t,x,y,z,qx,qy,qz")
    code, out, err = run(["identify", str(path), "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["type"] == "revolute"


def test_quaternion_within_tolerance_is_renormalised(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = door_rows()
    for r in rows:
        r[4:8] = [v * (1 + 9e-4) for v in r[4:8]]
    code, out, _ = run(["identify", str(write(tmp_path, rows)), "--json"], capsys)
    assert code == 0 and json.loads(out)["type"] == "revolute"


def _bad(tmp_path: Path, capsys: pytest.CaptureFixture[str], path: Path, *needles: str) -> None:
    code, out, err = run(["identify", str(path)], capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1, err
    for needle in needles:
        assert needle in err, err


def test_missing_column(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = [r[:7] for r in door_rows()]
    _bad(tmp_path, capsys, write(tmp_path, rows, "t,x,y,z,qx,qy,qz"), "missing column(s) qw")


def test_nan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows: list[list[float]] = door_rows()
    rows[3][2] = float("nan")
    _bad(tmp_path, capsys, write(tmp_path, rows), "line 5", "'y' is NaN")


def test_not_a_number(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows: list[list[str]] = [[str(v) for v in r] for r in door_rows()]
    rows[7][1] = "abc"
    _bad(tmp_path, capsys, write(tmp_path, rows), "line 9", "'x' is not a number")


def test_quaternion_far_from_unit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = door_rows()
    rows[10][4:8] = [v * 1.002 for v in rows[10][4:8]]
    _bad(tmp_path, capsys, write(tmp_path, rows), "line 12", "quaternion norm 1.002")


def test_fewer_than_ten_rows(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _bad(tmp_path, capsys, write(tmp_path, door_rows()[:9]), "only 9 data row(s)", "at least 10")


def test_time_not_increasing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = door_rows()
    rows[20][0] = rows[19][0]
    _bad(tmp_path, capsys, write(tmp_path, rows), "line 22", "is not after the previous")


def test_unreadable_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _bad(tmp_path, capsys, tmp_path / "absent.csv", "cannot read")
    _bad(tmp_path, capsys, tmp_path, "cannot read")  # a directory
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00t,x\n")
    _bad(tmp_path, capsys, binary, "cannot read")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    _bad(tmp_path, capsys, empty, "empty")


def test_partial_wrench_and_ragged_rows(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = [r[:11] for r in door_rows()]
    _bad(tmp_path, capsys, write(tmp_path, rows, HEADER.rsplit(",", 3)[0]),
         "wrench columns incomplete", "mx,my,mz")
    ragged = door_rows()
    ragged[4] = ragged[4][:10]
    _bad(tmp_path, capsys, write(tmp_path, ragged), "line 6", "expected 14 fields, got 10")


def test_module_entry_point_in_a_subprocess(tmp_path: Path) -> None:
    path = write(tmp_path, door_rows())
    cmd = [sys.executable, "-m", "services.identifier.cli", "identify", str(path), "--json"]
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["type"] == "revolute"
    bad = write(tmp_path, door_rows()[:5])
    done = subprocess.run(cmd[:-2] + [str(bad)], cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "only 5" in done.stderr


def test_screwrail_console_script_runs_identify(tmp_path: Path) -> None:
    """Wired into screwrail/cli.py: `.venv/bin/screwrail identify FILE --json`."""
    exe = Path(sys.executable).parent / "screwrail"
    path = write(tmp_path, door_rows())
    done = subprocess.run([str(exe), "identify", str(path), "--json"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["type"] == "revolute"


def test_grasp_stiffness_flag_corrects_a_compliant_door(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A door held through a soft grasp (fake pitch ~1 mm/rad): revolute by default (the
    tracker prior's pitch floor is 28.6 mm/rad); as robot kinematics (`--raw`, no prior)
    revolute with the compliance regressed from the data, helical with the poses as measured
    (`--rigid-grasp`), and revolute there with the stated stiffness."""
    k = (3.0e4, 300.0)
    truth = make_truth("revolute", [0, 0, -1.0], 0.30, 0.0, np.deg2rad(60.0))
    demo = compliant_demonstration(truth, k, 1.0, np.random.default_rng(0))
    p, q = se3.pq_from_pose(demo.poses)
    rows = [[float(t), *pi, *qi, *fi] for t, pi, qi, fi in zip(demo.t, p, q, demo.wrenches,
                                                                 strict=True)]
    path = write(tmp_path, rows)
    code, out, _ = run(["identify", str(path), "--json"], capsys)
    assert code == 0 and json.loads(out)["type"] == "revolute", out
    code, out, _ = run(["identify", str(path), "--json", "--raw"], capsys)
    got = json.loads(out)
    assert code == 0 and got["type"] == "revolute", out
    # the regressed stiffness is the grasp's within 25 %
    assert got["grasp_compliance"]["stiffness_N_per_m"] == pytest.approx(k[0], rel=0.25)
    assert got["grasp_compliance"]["stiffness_Nm_per_rad"] == pytest.approx(k[1], rel=0.25)
    code, out, _ = run(["identify", str(path), "--json", "--raw", "--rigid-grasp"], capsys)
    assert code == 0 and json.loads(out)["type"] == "helical"
    # no stiffness, but a stated robot-grade prior (axial drift 0.5 mm/rad: floor 1.5 mm/rad)
    code, out, _ = run(["identify", str(path), "--json", "--raw", "--rigid-grasp",
                        "--sensor-prior", "0.5", "0.5"], capsys)
    assert code == 0 and json.loads(out)["type"] == "revolute", out
    code, out, _ = run(["identify", str(path), "--json", "--raw", "--grasp-stiffness", "3e4",
                        "300"], capsys)
    assert code == 0 and json.loads(out)["type"] == "revolute", out


def test_grasp_stiffness_needs_the_wrench(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = [r[:8] for r in door_rows()]
    path = write(tmp_path, rows, header="t,x,y,z,qx,qy,qz,qw")
    code, _, err = run(["identify", str(path), "--grasp-stiffness", "3e4", "300"], capsys)
    assert code == cli.EXIT_BAD_INPUT and "fx,fy,fz,mx,my,mz" in err
    code, _, err = run(["identify", str(path), "--grasp-stiffness", "-1", "300"], capsys)
    assert code == cli.EXIT_BAD_INPUT and "grasp_stiffness" in err
