"""docker-compose.yml: valid per the compose specification's JSON Schema, every command a real
entry point, and the same service list as `screwrail up`."""

from __future__ import annotations

import argparse
import copy
import importlib
import json
import tomllib
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from screwrail.runtime import cli as runtime_cli
from screwrail.runtime import compose
from screwrail.runtime.compose import (
    COMPOSE_FILE,
    REALTIME_OVERRIDE,
    REPO_ROOT,
    interpolate,
    load_compose,
    merged,
    services,
)
from screwrail.runtime.launcher import add_arguments, build
from screwrail.runtime.scheduling import MOTION_PATH
from services.identifier.node import parse_stiffness
from services.simulator.mismatch import DEFAULT

# compose_spec.json is vendored from the PyPI package docker-compose 1.29.2
# (compose/config/compose_spec.json, Apache-2.0): the compose specification's JSON Schema.
SCHEMA = json.loads((Path(__file__).parent / "data" / "compose_spec.json").read_text())


def validator() -> Any:
    # the file names draft 2019-09 by a non-canonical URL (".../draft/2019-09/schema#")
    assert "2019-09" in SCHEMA["$schema"]
    jsonschema.Draft201909Validator.check_schema(SCHEMA)
    return jsonschema.Draft201909Validator(SCHEMA)


def test_compose_file_is_valid_per_the_compose_spec() -> None:
    doc = load_compose()
    errors = sorted(validator().iter_errors(doc), key=str)
    assert not errors, "\n".join(f"{list(e.path)}: {e.message}" for e in errors)


def test_the_realtime_override_is_valid_and_hosts_the_controller_in_the_simulator() -> None:
    """docker-compose.realtime.yml, alone and merged: valid; the simulator's command names the
    controller stage, the controller service is left to a profile, every service runs on the
    real-time clock."""
    override = load_compose(REALTIME_OVERRIDE)
    merged_doc = merged(load_compose(), override)
    for doc in (override, merged_doc):
        errors = sorted(validator().iter_errors(doc), key=str)
        assert not errors, "\n".join(f"{list(e.path)}: {e.message}" for e in errors)
    specs = {s.name: s for s in services({}, overrides=(REALTIME_OVERRIDE,))}
    assert "controller" not in specs
    assert specs["simulator"].command[-2:] == ("--host", "controller")
    assert "controller" not in specs["simulator"].environment["SIM_WAIT_FOR"].split(",")
    assert {s.environment.get("SCREWRAIL_CLOCK") for n, s in specs.items()
            if "SCREWRAIL_SCENARIO" in s.environment} == {"realtime"}
    split = {s.name for s in services({}, ("split",), overrides=(REALTIME_OVERRIDE,))}
    assert "controller" in split


def test_the_rtprio_override_raises_the_limit_of_the_motion_path_only() -> None:
    """docker-compose.rtprio.yml over the real-time grouping: valid, and the rtprio limit on
    the motion path's services alone; the real-time override itself sets no ulimit (an engine
    that may not raise it would refuse to start the containers)."""
    rtprio = compose.REPO_ROOT / "docker-compose.rtprio.yml"
    doc = merged(merged(load_compose(), load_compose(REALTIME_OVERRIDE)), load_compose(rtprio))
    errors = sorted(validator().iter_errors(doc), key=str)
    assert not errors, "\n".join(f"{list(e.path)}: {e.message}" for e in errors)
    limited = {n for n, svc in doc["services"].items() if "ulimits" in svc}
    assert limited == set(MOTION_PATH)
    assert all(doc["services"][n]["ulimits"]["rtprio"] == 99 for n in limited)
    assert not any("ulimits" in svc for svc in load_compose(REALTIME_OVERRIDE)["services"]
                   .values())


@pytest.mark.parametrize(
    "mutate",
    [
        lambda d: d["services"]["simulator"].update(comand=["x"]),  # unknown key
        lambda d: d["services"]["controller"].update(restart=["on-failure"]),  # wrong type
        lambda d: d["services"]["router"].update(depends_on="simulator"),  # not a list
        lambda d: d.update(servics={}),  # unknown top-level key
    ],
)
def test_the_validator_rejects_broken_compose_files(mutate: Any) -> None:
    doc = copy.deepcopy(load_compose())
    mutate(doc)
    assert list(validator().iter_errors(doc)), "a broken compose file passed validation"


def test_every_command_resolves_to_a_real_entry_point() -> None:
    scripts = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    module_name, func = scripts["screwrail"].split(":")
    assert callable(getattr(importlib.import_module(module_name), func))
    parser = argparse.ArgumentParser()
    runtime_cli.register(parser.add_subparsers(dest="command", required=True))
    doc = load_compose()
    for name, svc in doc["services"].items():
        cmd = svc["command"]
        assert cmd[:2] == ["screwrail", "run"], f"{name}: {cmd}"
        assert cmd[2] == name, f"service {name} runs {cmd[2]}: names must match"
        module = importlib.import_module(runtime_cli.SERVICE_MODULES[cmd[2]])
        assert callable(module.add_arguments) and callable(module.run)
        args = parser.parse_args(cmd[1:])
        assert args.handler is runtime_cli.run_service and args.service == name
        runtime_cli.service_parser(name).parse_args(args.service_args)  # its flags parse


def test_compose_services_equal_the_launchers() -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    # the viewer service is the containers' way to watch; `up --viewer` starts its own
    compose_names = set(load_compose()["services"]) - {"viewer"}
    with_rec, _ = build(parser.parse_args(["--record", "x.rrd"]))
    without, variables = build(parser.parse_args([]))
    watched, watched_vars = build(parser.parse_args(["--viewer", "web", "--viewer-port", "9191"]))
    assert {p.name for p in watched} == compose_names
    telemetry = next(p for p in watched if p.name == "telemetry")
    assert telemetry.env["TELEMETRY_VIEWER"] == "rerun+http://127.0.0.1:9876/proxy"
    assert telemetry.env["TELEMETRY_RECORD"].endswith("stack.rrd")
    assert {p.name for p in with_rec} == compose_names
    assert {p.name for p in without} == compose_names - {"telemetry"}
    assert compose_names | {"viewer"} <= set(runtime_cli.SERVICE_MODULES)
    # every endpoint the launcher hands out is loopback
    for p in with_rec:
        for key in ("ZENOH_CONNECT", "ZENOH_LISTEN", "OPERATOR_HOST", "OPERATOR_BRIDGE_HOST"):
            if key in p.env:
                assert "127.0.0.1" in p.env[key], (p.name, key, p.env[key])
    assert [p.name for p in without][0] == "router"


def test_compose_defaults_point_at_the_router_service() -> None:
    specs = {s.name: s for s in services({})}
    assert specs["controller"].environment["ZENOH_CONNECT"] == "tcp/router:7447"
    assert specs["router"].environment["ZENOH_LISTEN"] == "tcp/0.0.0.0:7447"


@pytest.mark.parametrize(
    ("text", "env", "want"),
    [
        ("${A:-x}", {}, "x"),
        ("${A:-x}", {"A": ""}, "x"),
        ("${A-x}", {"A": ""}, ""),
        ("${A-x}", {}, "x"),
        ("${A}", {"A": "v"}, "v"),
        ("$A/b", {"A": "v"}, "v/b"),
        ("$$A", {"A": "v"}, "$A"),
        ("tcp/${H:-router}:${P:-7447}", {"P": "1"}, "tcp/router:1"),
    ],
)
def test_interpolation(text: str, env: dict[str, str], want: str) -> None:
    assert interpolate(text, env) == want


def test_the_image_build_takes_every_package() -> None:
    """Every package pyproject installs is copied into the image's build stage and let
    through .dockerignore (building and running the image: tests/containers)."""
    text = (REPO_ROOT / "Dockerfile").read_text()
    ignore = (REPO_ROOT / ".dockerignore").read_text().splitlines()
    pkgs = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    for pattern in pkgs["packages"]["find"]["include"]:
        top = pattern.rstrip("*")
        assert f"COPY {top} ./{top}" in text, f"Dockerfile does not copy {top}/"
        assert f"!{top}" in ignore, f".dockerignore leaves {top}/ out of the build context"
    assert yaml.safe_load(COMPOSE_FILE.read_text())["services"]["router"]["build"]["context"] \
        == "."


def test_identifier_is_told_the_simulated_grasp_stiffness() -> None:
    """The identifier's default grasp stiffness is the simulated gripper's (one value, two
    places: docker-compose.yml for the processes, mismatch.DEFAULT for the plant)."""
    env = {s.name: s for s in services({})}["identifier"].environment
    assert parse_stiffness(env["IDENTIFIER_GRASP_STIFFNESS"]) == DEFAULT.attachment_stiffness
    rigid = {s.name: s for s in services({"IDENTIFIER_GRASP_STIFFNESS": ""})}["identifier"]
    assert parse_stiffness(rigid.environment["IDENTIFIER_GRASP_STIFFNESS"]) is None
    assert env["IDENTIFIER_PUBLISH_ESTIMATE"] == ""


@pytest.mark.parametrize("text", ["1", "a b", "0 300", "3e4 -1", "nan 1", "1 2 3"])
def test_bad_grasp_stiffness_is_refused(text: str) -> None:
    with pytest.raises(ValueError, match="grasp stiffness"):
        parse_stiffness(text)
