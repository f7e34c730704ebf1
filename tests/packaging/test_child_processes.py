"""How `screwrail up` and the demo start their services: in the caller's working folder,
importing the same packages as the caller (and never a same-named folder there)."""

from __future__ import annotations

import os
import site
import sys
from pathlib import Path

from screwrail.runtime.compose import services
from screwrail.runtime.launcher import import_path_env, import_root, process_specs

ROOT = Path(__file__).resolve().parents[2]


def test_services_run_the_cli_without_the_working_folder_on_the_import_path() -> None:
    procs = process_specs(services({}), {})
    assert procs
    for p in procs:
        assert p.argv[:4] == (sys.executable, "-P", "-m", "screwrail.cli"), p.argv


def test_a_source_tree_is_put_on_the_childs_import_path() -> None:
    """Run from this checkout the packages are not in site-packages: the child gets it."""
    assert import_root() == ROOT
    sites = {str(Path(p).resolve()) for p in site.getsitepackages()}
    assert str(ROOT) not in sites
    env = import_path_env({"PYTHONPATH": f"/elsewhere{os.pathsep}/other"})
    assert env == {"PYTHONPATH": os.pathsep.join([str(ROOT), "/elsewhere", "/other"])}
    assert import_path_env({"PYTHONPATH": str(ROOT)}) == {}
    for p in process_specs(services({}), {}):
        assert p.env["PYTHONPATH"].split(os.pathsep)[0] == str(ROOT)
