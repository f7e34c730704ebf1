"""docker-compose.yml gives every service that connects to the router its own Zenoh config
file (access control / TLS, docs/security.md): ZENOH_CONFIG from ZENOH_CONFIG_<SERVICE>,
and the same read-only config directory mounted at the same path in each of them. Checked
against the generator (`screwrail.runtime.access_control`) and the nodes' own parsers, so
the compose file, the generated files and the flags cannot drift apart."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from screwrail.runtime import cli as runtime_cli
from screwrail.runtime.access_control import ROUTER_USER, write_deployment
from screwrail.runtime.compose import load_compose, services

PROFILES = ("telemetry",)


def _zenoh_clients() -> list[str]:
    """Compose services whose node has --zenoh-config (the router and every Zenoh client)."""
    out = []
    for name in load_compose()["services"]:
        parser = runtime_cli.service_parser(name)
        if any("--zenoh-config" in a.option_strings for a in parser._actions):
            out.append(name)
    return out


def test_every_zenoh_service_gets_its_own_config_variable_and_the_same_mount() -> None:
    doc = load_compose()["services"]
    clients = _zenoh_clients()
    assert set(clients) >= {"router", "simulator", "controller", "reshaper", "identifier",
                            "operator_bridge", "telemetry"}, clients
    mounts = set()
    for name, svc in doc.items():
        env = svc.get("environment", {})
        if name in clients:
            assert env.get("ZENOH_CONFIG") == f"${{ZENOH_CONFIG_{name.upper()}:-}}", (name, env)
            vols = [v for v in svc.get("volumes", []) if "ZENOH_CONFIG_DIR" in v]
            assert len(vols) == 1 and vols[0].endswith(":ro"), (name, svc.get("volumes"))
            mounts.add(vols[0])
        else:  # not a Zenoh session: no config, no credentials mounted
            assert "ZENOH_CONFIG" not in env, name
            assert not any("ZENOH_CONFIG_DIR" in v for v in svc.get("volumes", [])), name
    assert len(mounts) == 1, mounts  # one directory, the same path in every container
    # unset (`screwrail up`, a plain `docker compose up`): no config anywhere
    specs = {s.name: s for s in services({}, PROFILES)}
    assert all(specs[n].environment["ZENOH_CONFIG"] == "" for n in clients)


def test_generated_files_reach_each_node_as_its_own_identity(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the generator's directory and one variable per service, every service's
    ZENOH_CONFIG names the file of its own user (the router: the access-control file), and
    its parser takes it as --zenoh-config."""
    clients = _zenoh_clients()
    dep = write_deployment(tmp_path / "zenoh")
    files = {n: str(dep.router if n == "router" else dep.clients[n]) for n in clients}
    variables = {"ZENOH_CONFIG_DIR": str(dep.directory)}
    variables |= {f"ZENOH_CONFIG_{n.upper()}": f for n, f in files.items()}
    specs = {s.name: s for s in services(variables, PROFILES)}
    for name in clients:
        path = specs[name].environment["ZENOH_CONFIG"]
        assert path == files[name]
        assert Path(path).parent == dep.directory  # inside the one mounted directory
        cfg = json.loads(Path(path).read_text())
        usrpwd = cfg["transport"]["auth"]["usrpwd"]
        assert usrpwd["user"] == (ROUTER_USER if name == "router" else name)
        if name == "router":
            assert cfg["access_control"]["enabled"] is True
        monkeypatch.setenv("ZENOH_CONFIG", path)
        args = runtime_cli.service_parser(name).parse_args([])
        assert args.zenoh_config == path, name
