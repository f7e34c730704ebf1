"""The package as a user installs it: build the wheel from a copy of the sources, install it
into a fresh virtual environment (no system site-packages, not editable), and run the demo
and an experiment from an empty folder, away from the source tree.

The outputs must appear in that folder (the services run in the caller's working folder),
and nothing may be read from the source tree: the topology, Table I, the robot model and
the schemas come from the installed package data.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SOURCES = ("pyproject.toml", "README.md", "screwrail", "se3", "schemas", "robots", "services",
           "experiments", "drivers")
PACKAGE_DATA = ("screwrail/data/docker-compose.yml", "screwrail/data/paper_table1.json",
                "robots/data/indy7.json", "schemas/json/joint_state.json")

pytestmark = [pytest.mark.slow, pytest.mark.timeout(3000)]


def _clean_env(home: Path) -> dict[str, str]:
    """The environment of a user's shell: no PYTHONPATH into the sources, no active venv."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME", "PYTHONSAFEPATH")}
    env["MPLBACKEND"] = "Agg"
    env["HOME"] = env.get("HOME", str(home))
    return env


def _run(argv: list[str], cwd: Path, env: dict[str, str], timeout: float) -> str:
    proc = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, (
        f"{' '.join(argv)} (in {cwd}) exited {proc.returncode}:\n"
        f"{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}")
    return proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    """(the venv's bin folder, a user's environment) with the built wheel installed."""
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        else:
            shutil.copy2(path, src / name)
    env = _clean_env(base)
    dist = base / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--wheel-dir", str(dist),
          str(src)], base, env, timeout=900)
    (wheel,) = dist.glob("screwrail-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = [p for p in PACKAGE_DATA if p not in names]
    assert not missing, f"the wheel lacks package data: {missing}"
    env_dir = base / "venv"
    venv.EnvBuilder(with_pip=True, system_site_packages=False, clear=True).create(env_dir)
    bin_dir = env_dir / "bin"
    _run([str(bin_dir / "python"), "-m", "pip", "install", "--quiet", str(wheel)], base, env,
         timeout=1800)
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(env_dir)
    return bin_dir, env


def test_the_installed_package_does_not_import_from_the_sources(
        installed: tuple[Path, dict[str, str]], tmp_path: Path) -> None:
    bin_dir, env = installed
    out = _run([str(bin_dir / "python"), "-c",
                "import screwrail, services, experiments, schemas, robots, se3, drivers; "
                "print(screwrail.__file__, services.__file__)"], tmp_path, env, timeout=300)
    assert "site-packages" in out and str(ROOT) not in out, out


def test_the_stand_alone_driver_is_installed_with_its_commands(
        installed: tuple[Path, dict[str, str]], tmp_path: Path) -> None:
    """The MuJoCo torque driver (drivers/mujoco_torque) comes with the wheel, under both of
    its commands."""
    bin_dir, env = installed
    module = _run([str(bin_dir / "python"), "-m", "drivers.mujoco_torque", "--help"], tmp_path,
                  env, timeout=300)
    run = _run([str(bin_dir / "screwrail"), "run", "mujoco_driver", "--help"], tmp_path, env,
               timeout=300)
    for out in (module, run):
        assert "--watchdog-steps" in out and "--connect" in out, out
    where = _run([str(bin_dir / "python"), "-c",
                  "import drivers.mujoco_torque.node as n; print(n.__file__)"], tmp_path, env,
                 timeout=300)
    assert "site-packages" in where and str(ROOT) not in where, where


def test_demo_runs_from_an_empty_folder(installed: tuple[Path, dict[str, str]],
                                        tmp_path: Path) -> None:
    bin_dir, env = installed
    work = tmp_path / "user"
    work.mkdir()
    _run([str(bin_dir / "screwrail"), "demo", "--quick"], work, env, timeout=2400)
    out = work / "out"
    for name in ("summary.json", "demo.rrd", "careless_stream.jsonl"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["phases"]) >= {"identify", "C3", "C4"}
    assert summary["phases"]["C4"]["protective_stops"] == 0


def test_experiment_table1_runs_from_an_empty_folder(installed: tuple[Path, dict[str, str]],
                                                     tmp_path: Path) -> None:
    bin_dir, env = installed
    work = tmp_path / "user"
    work.mkdir()
    _run([str(bin_dir / "screwrail"), "experiment", "table1", "--scale", "0.2", "--jobs", "2",
          "--no-progress"], work, env, timeout=2400)
    results = work / "experiment-results"
    rows = json.loads((results / "table1.json").read_text())
    assert rows, "table1.json is empty"
    assert (results / "report.md").is_file()
