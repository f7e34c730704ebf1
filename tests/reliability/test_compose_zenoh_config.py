"""Access control is on by default in docker-compose.yml and `screwrail up` (docs/security.md):
the router container's one-shot init step writes one identity per service into one named
volume per identity, each other service mounts only its own volume and loads its own file;
`screwrail up` writes the same files per run into a private temporary folder. Checked against the
generator (`screwrail.runtime.access_control`) and the nodes' own parsers, so the compose
file, the generated files and the flags cannot drift apart. The router's enforcement of
these defaults: test_default_access_control.py."""

from __future__ import annotations

import argparse
import json
import logging
import os
import stat
from pathlib import Path

import pytest

from schemas.keys import SERVICES
from screwrail.runtime import access_control as acl
from screwrail.runtime import cli as runtime_cli
from screwrail.runtime.compose import load_compose, services
from screwrail.runtime.launcher import CREDENTIALS_VARIABLE, add_arguments, build

PROFILES = ("telemetry",)
MOUNT_ROOT = "/etc/screwrail/zenoh"


def _zenoh_clients() -> list[str]:
    """Compose services whose node has --zenoh-config (the router and every Zenoh client)."""
    out = []
    for name, svc in load_compose()["services"].items():
        parser = runtime_cli.service_parser(svc["command"][2])
        if any("--zenoh-config" in a.option_strings for a in parser._actions):
            out.append(name)
    return out


def _zenoh_volumes(svc: dict[str, object]) -> list[str]:
    vols = svc.get("volumes") or []
    assert isinstance(vols, list)
    return [v for v in vols if isinstance(v, str) and v.startswith("zenoh_")]


def test_each_zenoh_service_mounts_only_its_own_identity() -> None:
    doc = load_compose()
    svcs = doc["services"]
    clients = _zenoh_clients()
    assert set(clients) >= {"router", "simulator", "controller", "reshaper", "identifier",
                            "operator_bridge", "telemetry", "summary"}, clients
    users = (acl.ROUTER_USER, *SERVICES)
    for name, svc in svcs.items():
        env = svc.get("environment", {})
        own = f"{MOUNT_ROOT}/{name}"
        if name in clients:
            assert env.get("ZENOH_CONFIG") == (
                f"${{ZENOH_CONFIG_{name.upper()}:-{own}/{name}.json5}}"), (name, env)
        if name == "router":  # its init step writes every identity (the supervisor's too)
            assert _zenoh_volumes(svc) == [f"zenoh_{u}:{MOUNT_ROOT}/{u}" for u in users]
        elif name in clients:
            assert _zenoh_volumes(svc) == [f"zenoh_{name}:{own}:ro"], (name, svc.get("volumes"))
            # it starts once the router is healthy, so after the init step
            assert svc["depends_on"] == {"router": {"condition": "service_healthy"}}, name
        else:  # not a Zenoh session: no config, no credentials mounted
            assert "ZENOH_CONFIG" not in env, name
            assert not _zenoh_volumes(svc), name
    assert set(doc["volumes"]) == {f"zenoh_{u}" for u in users}
    # the init step, then the router as the service user; the switch reaches the init step
    router = svcs["router"]
    assert router["user"] == "0:0"
    assert router["entrypoint"][:2] == ["sh", "-c"]
    step = router["entrypoint"][2]
    assert step.startswith(f"screwrail acl --init {MOUNT_ROOT} --owner 1000:1000 && exec "
                           "setpriv --reuid=1000 --regid=1000"), step
    assert router["environment"][acl.ACCESS_CONTROL_VARIABLE] == (
        f"${{{acl.ACCESS_CONTROL_VARIABLE}:-on}}")
    args = acl.build_parser().parse_args(step.split(" && ")[0].split()[2:])
    assert args.init and args.owner == (1000, 1000) and str(args.directory) == MOUNT_ROOT


def _private(path: Path, mode: int) -> bool:
    return stat.S_IMODE(path.stat().st_mode) == mode


def test_the_init_service_writes_private_files_once_and_honours_the_switch(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """`screwrail acl --init DIR --owner UID:GID` (the compose init step): one
    folder per identity (0700) with its file (0600), kept on the next start, rewritten when
    damaged; SCREWRAIL_ACCESS_CONTROL=off writes open files and warns; a typo is an error."""
    d = tmp_path / "zenoh"
    owner = f"{os.getuid()}:{os.getgid()}"
    monkeypatch.delenv(acl.ACCESS_CONTROL_VARIABLE, raising=False)
    assert acl.main(["--init", str(d), "--owner", owner]) == 0
    router, dictionary, clients = acl.deployment_paths(d, SERVICES, per_service=True)
    for user in (acl.ROUTER_USER, *SERVICES):
        assert _private(d / user, 0o700), user
        assert sorted(p.name for p in (d / user).iterdir()) == (
            ["credentials.txt", "router.json5"] if user == acl.ROUTER_USER
            else [f"{user}.json5"]), user
    for path in (router, dictionary, *clients.values()):
        assert _private(path, 0o600), path
        assert (path.stat().st_uid, path.stat().st_gid) == (os.getuid(), os.getgid())
    cfg = json.loads(router.read_text())
    assert cfg["access_control"]["enabled"] is True
    assert cfg["transport"]["auth"]["usrpwd"]["dictionary_file"] == str(dictionary.resolve())
    first = clients["controller"].read_text()
    assert json.loads(first)["transport"]["auth"]["usrpwd"]["user"] == "controller"

    # the next start keeps the files (running services keep their passwords)
    assert acl.main(["--init", str(d)]) == 0
    assert clients["controller"].read_text() == first
    # a damaged deployment is written anew, whole
    clients["reshaper"].write_text("{}")
    assert acl.main(["--init", str(d)]) == 0
    assert clients["controller"].read_text() != first
    assert acl._complete(d, SERVICES) is not None

    # off: open files, the stale dictionary gone, a warning
    monkeypatch.setenv(acl.ACCESS_CONTROL_VARIABLE, "off")
    with caplog.at_level(logging.WARNING, logger=acl.__name__):
        assert acl.main(["--init", str(d)]) == 0
    assert acl.OFF_WARNING in caplog.text
    assert json.loads(router.read_text()) == {} and not dictionary.exists()
    assert all(json.loads(p.read_text()) == {} for p in clients.values())
    # on again: a new access-controlled deployment
    monkeypatch.setenv(acl.ACCESS_CONTROL_VARIABLE, "on")
    assert acl.main(["--init", str(d)]) == 0
    assert json.loads(router.read_text())["access_control"]["enabled"] is True
    monkeypatch.setenv(acl.ACCESS_CONTROL_VARIABLE, "of")
    assert acl.main(["--init", str(d)]) == 2


def _up_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(list(argv))


def test_screwrail_up_gives_each_process_its_own_identity_from_a_private_folder(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv(acl.ACCESS_CONTROL_VARIABLE, raising=False)
    procs, variables = build(_up_args("--record", "x.rrd"))
    folder = Path(variables[CREDENTIALS_VARIABLE])
    assert _private(folder, 0o700)
    clients = set(_zenoh_clients())
    for p in procs:
        if p.name not in clients:
            assert "ZENOH_CONFIG" not in p.env, p.name
            continue
        path = Path(p.env["ZENOH_CONFIG"])
        assert path.parent == folder / p.name and _private(path, 0o600), (p.name, path)
        cfg = json.loads(path.read_text())
        usrpwd = cfg["transport"]["auth"]["usrpwd"]
        assert usrpwd["user"] == (acl.ROUTER_USER if p.name == "router" else p.name)
        if p.name == "router":
            assert cfg["access_control"]["enabled"] is True
        monkeypatch.setenv("ZENOH_CONFIG", str(path))
        command = next(s.command for s in services(variables, PROFILES) if s.name == p.name)
        args = runtime_cli.service_parser(command[2]).parse_args([])
        assert args.zenoh_config == str(path), p.name
    # a second run has its own folder and passwords
    _, again = build(_up_args())
    assert again[CREDENTIALS_VARIABLE] != str(folder)
    assert (Path(again["ZENOH_CONFIG_CONTROLLER"]).read_text()
            != Path(variables["ZENOH_CONFIG_CONTROLLER"]).read_text())


def test_screwrail_up_turned_off_writes_open_files_and_warns(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setenv(acl.ACCESS_CONTROL_VARIABLE, "off")
    with caplog.at_level(logging.WARNING):
        procs, _ = build(_up_args())
    assert acl.OFF_WARNING in caplog.text
    configs = [p.env["ZENOH_CONFIG"] for p in procs if "ZENOH_CONFIG" in p.env]
    assert len(configs) >= 7
    assert all(json.loads(Path(c).read_text()) == {} for c in configs)
    monkeypatch.setenv(acl.ACCESS_CONTROL_VARIABLE, "maybe")
    with pytest.raises(SystemExit, match="expected 'on' or 'off'"):
        build(_up_args())
