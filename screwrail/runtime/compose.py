"""Read docker-compose.yml as the launcher's service list (one source for both).

The repository's root ``docker-compose.yml`` is the one source of the topology; the package
carries a byte-identical copy, ``screwrail/data/docker-compose.yml`` (package data, so an
installed package reads it; `make sync-data` refreshes it and a test fails when they differ).

Supports what our compose file uses: services with ``command`` (list), ``environment``
(mapping), ``depends_on`` (list), ``restart``, ``profiles``; YAML anchors/merge keys; and the
compose interpolation forms ``${VAR}``, ``${VAR:-default}``, ``${VAR-default}``, ``$VAR``,
``$$`` (a literal ``$``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

COMPOSE_FILE = Path(__file__).resolve().parents[1] / "data" / "docker-compose.yml"
"""The topology the launcher runs: the packaged copy of the root docker-compose.yml."""
REALTIME_OVERRIDE = COMPOSE_FILE.with_name("docker-compose.realtime.yml")
"""The real-time grouping (the controller's stage in the driver's loop): the packaged copy of
the root docker-compose.realtime.yml, applied over the compose file as ``docker compose -f
docker-compose.yml -f docker-compose.realtime.yml`` would."""
REPO_ROOT = Path(__file__).resolve().parents[2]
"""The folder above the packages: a source checkout's root when run from one (where its
tests find pyproject.toml and the Dockerfile). Nothing at run time reads from it."""

_VAR = re.compile(
    r"\$(?:(\$)|\{([A-Za-z_][A-Za-z0-9_]*)(?:(:?-)([^}]*))?\}|([A-Za-z_][A-Za-z0-9_]*))"
)


class ComposeError(ValueError):
    """The compose file is not what the launcher can run."""


def interpolate(text: str, variables: Mapping[str, str]) -> str:
    """Compose variable interpolation of one string."""

    def sub(m: re.Match[str]) -> str:
        if m.group(1):
            return "$"
        name = m.group(2) or m.group(5)
        op, default = m.group(3), m.group(4) or ""
        value = variables.get(name)
        if op == ":-":
            return value if value else default
        if op == "-":
            return value if value is not None else default
        return value or ""

    return _VAR.sub(sub, text)


@dataclass(frozen=True)
class ServiceSpec:
    """One service as the launcher runs it."""

    name: str
    command: tuple[str, ...]
    environment: dict[str, str]
    depends_on: tuple[str, ...]
    restart: str
    profiles: tuple[str, ...]


def load_compose(path: Path = COMPOSE_FILE) -> dict[str, Any]:
    """The parsed compose document (anchors and merge keys resolved)."""
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError, RecursionError) as exc:
        raise ComposeError(f"cannot read {path}: {exc}") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("services"), dict):
        raise ComposeError(f"{path}: no services mapping")
    for name, svc in doc["services"].items():
        if not isinstance(name, str) or not isinstance(svc, dict):
            raise ComposeError(f"{path}: service {name!r} must be a name with a mapping")
    return doc


def _names(name: str, what: str, value: Any) -> tuple[str, ...]:
    """A list of names (or a mapping's keys, for depends_on) as strings."""
    if value is None:
        return ()
    if isinstance(value, dict):
        value = list(value)
    if not isinstance(value, list) or not all(isinstance(v, str | int) for v in value):
        raise ComposeError(f"service {name}: {what} must be a list of names")
    return tuple(str(v) for v in value)


def merged(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Compose's merge of an override file: a service's mappings (``environment``) merge key
    by key, its ``volumes`` are appended, every other value (``command``, ``profiles``, ...)
    is replaced; new services are added; top-level mappings (``volumes``) merge."""
    out = dict(base)
    for key, value in override.items():
        if key != "services" and isinstance(value, dict) and isinstance(base.get(key), dict):
            out[key] = {**base[key], **value}
        elif key != "services":
            out[key] = value
    out["services"] = dict(base["services"])
    for name, svc in override["services"].items():
        old = out["services"].get(name)
        if old is None:
            out["services"][name] = svc
            continue
        new = dict(old)
        for key, value in svc.items():
            if isinstance(value, dict) and isinstance(old.get(key), dict):
                new[key] = {**old[key], **value}
            elif key == "volumes" and isinstance(value, list) and isinstance(old.get(key), list):
                new[key] = [*old[key], *(v for v in value if v not in old[key])]
            else:
                new[key] = value
        out["services"][name] = new
    return out


def services(
    variables: Mapping[str, str],
    profiles: tuple[str, ...] = (),
    path: Path = COMPOSE_FILE,
    overrides: tuple[Path, ...] = (),
) -> list[ServiceSpec]:
    """The services of the compose file (with `overrides` applied in order) active under
    `profiles`, interpolated with `variables`, in dependency order (a service after
    everything it depends on)."""
    doc = load_compose(path)
    for extra in overrides:
        doc = merged(doc, load_compose(extra))
    specs: dict[str, ServiceSpec] = {}
    for name, svc in doc["services"].items():
        svc_profiles = _names(name, "profiles", svc.get("profiles"))
        if svc_profiles and not set(svc_profiles) & set(profiles):
            continue
        cmd = svc.get("command")
        if not isinstance(cmd, list) or not cmd:
            raise ComposeError(f"service {name}: command must be a non-empty list")
        env_raw = svc.get("environment") or {}
        if not isinstance(env_raw, dict):
            raise ComposeError(f"service {name}: environment must be a mapping")
        specs[name] = ServiceSpec(
            name=name,
            command=tuple(interpolate(str(c), variables) for c in cmd),
            environment={
                str(k): interpolate("" if v is None else str(v), variables)
                for k, v in env_raw.items()
            },
            depends_on=_names(name, "depends_on", svc.get("depends_on")),
            restart=str(svc.get("restart", "no")),
            profiles=svc_profiles,
        )
    return _ordered(specs)


def variable_defaults(path: Path = COMPOSE_FILE) -> dict[str, str]:
    """What the compose file's services get in each environment variable when the user sets
    none (every profile): one value, or ``per service`` where the services differ."""
    seen: dict[str, set[str]] = {}
    everything = tuple({p for svc in load_compose(path)["services"].values()
                        for p in _names("", "profiles", svc.get("profiles"))})
    for spec in services({}, everything, path):
        for key, value in spec.environment.items():
            seen.setdefault(key, set()).add(value)
    return {k: (v.pop() if len(v) == 1 else "per service") for k, v in seen.items()}


def _ordered(specs: dict[str, ServiceSpec]) -> list[ServiceSpec]:
    out: list[ServiceSpec] = []
    state: dict[str, int] = {}

    def visit(name: str, chain: tuple[str, ...]) -> None:
        if state.get(name) == 2:
            return
        if state.get(name) == 1:
            raise ComposeError(f"depends_on cycle: {' -> '.join((*chain, name))}")
        if name not in specs:
            raise ComposeError(f"{chain[-1] if chain else '?'} depends on unknown service {name}")
        state[name] = 1
        for dep in specs[name].depends_on:
            visit(dep, (*chain, name))
        state[name] = 2
        out.append(specs[name])

    for name in specs:
        visit(name, ())
    return out
