"""Real tracked demonstrations (tests/data/articulation: a door and a drawer, camera-tracked
marker poses, no time stamps, no wrench) through `screwrail identify`, read as they are."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

import se3
from services.identifier import cli
from services.identifier.positions import circle_about_axis

DATA = Path(__file__).resolve().parents[1] / "data" / "articulation"
DOOR, DRAWER = DATA / "door.txt", DATA / "drawer.txt"


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, dict, str]:  # type: ignore[type-arg]
    parser = argparse.ArgumentParser(prog="screwrail")
    cli.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    code = args.handler(args)
    out = capsys.readouterr()
    return code, (json.loads(out.out) if code == 0 and out.out else {}), out.err


def _positions_only(src: Path, tmp_path: Path) -> Path:
    rows = np.loadtxt(src)[:, :3]
    path = tmp_path / f"{src.stem}-xyz.txt"
    path.write_text("\n".join(" ".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    return path


def _chord_radius(data: np.ndarray, axis: np.ndarray) -> float:
    """Model-free: mean positions of the closed (< 8 deg) and open (> 62 deg) frames and the
    angle between them (orientations about `axis`): r = chord / (2 sin(dtheta / 2))."""
    P = se3.pose_from_pq(data[:, :3], se3.quat_normalize(data[:, 3:7]))
    R = P[:, :3, :3]
    th = np.rad2deg(se3.so3_log(np.einsum("nij,kj->nik", R, R[0])) @ axis)
    th -= th.min()
    lo, hi = th < 8.0, th > 62.0
    chord = float(np.linalg.norm(data[hi, :3].mean(0) - data[lo, :3].mean(0)))
    dth = np.deg2rad(th[hi].mean() - th[lo].mean())
    return chord / (2.0 * np.sin(dth / 2.0))


def test_door_is_revolute(capsys: pytest.CaptureFixture[str]) -> None:
    code, obj, err = run(["identify", str(DOOR), "--json"], capsys)
    assert code == 0, err
    assert obj["type"] == "revolute", obj["reason"]
    assert obj["pitch"] == 0.0
    data = np.loadtxt(DOOR)
    assert obj["samples_used"] + obj["samples_rejected"] == len(data) == 413
    assert obj["samples_rejected"] < 0.05 * len(data)
    noise = obj["noise"]
    assert 2e-3 < noise["position_m"] < 20e-3 and 0.3 < noise["orientation_deg"] < 6.0
    assert obj["rho"] == pytest.approx(noise["position_m"] / np.deg2rad(noise["orientation_deg"]))
    # The radius agrees with the model-free chord between the closed and open frames (10.5 cm).
    axis = np.asarray(obj["axis"])
    assert abs(obj["radius"] - _chord_radius(data, axis)) < 0.03, obj["reason"]
    # The positions' circle about the same axis is far less certain here than the positions
    # on the measured angles (the reason names both standard errors): the arc is 11 cm long
    # and the positions carry ~8 mm noise, so the radius comes from positions on angles.
    assert "from the positions on angles" in obj["reason"]
    circle = circle_about_axis(data[:, :3], axis)
    assert circle.rms < 0.02


def test_door_needs_the_tracked_data_setup(capsys: pytest.CaptureFixture[str]) -> None:
    """As robot kinematics (fixed rho, no outlier rejection, no prior) the door is not even
    one-dimensional: the tracked set-up is what makes it identifiable."""
    code, obj, _ = run(["identify", str(DOOR), "--json", "--raw"], capsys)
    assert code == 0 and obj["type"] == "unknown" and obj["samples_rejected"] == 0


def test_drawer_is_prismatic(capsys: pytest.CaptureFixture[str]) -> None:
    code, obj, err = run(["identify", str(DRAWER), "--json"], capsys)
    assert code == 0, err
    assert obj["type"] == "prismatic", obj["reason"]
    assert obj["radius"] is None and obj["pitch"] is None
    p = np.loadtxt(DRAWER)[:, :3]
    _, _, vt = np.linalg.svd(p - p.mean(0))
    assert np.rad2deg(np.arccos(abs(float(np.dot(obj["axis"], vt[0]))))) < 5.0


def test_position_only_logs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The same logs cut to `x y z`. The door's 11 cm arc under ~8 mm noise fits a circle
    (F test) but fixes its axis only to ~14 deg: "too noisy", not a guess. The drawer is a
    line. (Precise position-only cases: test_tracked.py.)"""
    code, door, err = run(["identify", str(_positions_only(DOOR, tmp_path)), "--json",
                           "--rate", "30"], capsys)
    assert code == 0, err
    assert door["type"] == "unknown", door["reason"]
    assert door["reason"].startswith("too noisy: axis") and "revolute" in door["reason"]
    assert door["noise"]["orientation_deg"] is None
    code, drawer, err = run(["identify", str(_positions_only(DRAWER, tmp_path)), "--json"],
                            capsys)
    assert code == 0, err
    assert drawer["type"] == "prismatic", drawer["reason"]


@pytest.mark.parametrize("value", [1.1e95, 1e300])
def test_absurd_coordinate_gives_one_line_at_most(
    value: float, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A coordinate far out of any workspace: an estimate or exit 2 with one stderr line,
    never a traceback or a numerical warning."""
    rows = np.loadtxt(DOOR)
    rows[49, 0] = value
    path = tmp_path / "far.txt"
    path.write_text("\n".join(" ".join(repr(float(v)) for v in r) for r in rows) + "\n")
    parser = argparse.ArgumentParser(prog="screwrail")
    cli.register(parser.add_subparsers(dest="command", required=True))
    code = parser.parse_args(["identify", str(path), "--json"]).handler(
        parser.parse_args(["identify", str(path), "--json"]))
    err = capsys.readouterr().err
    assert code in (0, cli.EXIT_BAD_INPUT)
    assert err.count("\n") == (0 if code == 0 else 1), err
