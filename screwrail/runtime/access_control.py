"""Zenoh access control for a stack that spans machines, generated from the key table.

Every service authenticates to the router with its own user name and password (Zenoh
user/password authentication); the router's ``access_control`` block (eclipse-zenoh 1.x
format: ``rules``, ``subjects``, ``policies``, ``default_permission``) then decides, by user
name, who may publish what. The rules come from `schemas.keys.KEYS` (``publishers``):

- default: deny;
- every authenticated service may declare subscribers on and receive ``screwrail/**``;
- a service may publish (``put``, ingress at the router) only on the keys the table lists it
  as a publisher of, e.g. only ``controller`` on ``screwrail/*/cmd/torque`` and only
  ``operator_bridge`` on ``screwrail/*/operator/command``; ``stats/{service}`` only by that
  service.

`write_deployment(DIR)` writes ``router.json5`` (+ ``credentials.txt``, the router's password
dictionary) and one ``<service>.json5`` per service holding its credentials; a service loads
its file with ``--zenoh-config FILE`` / ``ZENOH_CONFIG=FILE`` (flags every node already has),
the router likewise (``screwrail run router --zenoh-config router.json5``). Optional TLS
(server-authenticated or mutual) is added to the same files (`TlsFiles`). docs/security.md
says how to deploy them.

Per-service layout (``per_service=True``): ``DIR/router/{router.json5, credentials.txt}`` and
``DIR/<service>/<service>.json5``, one folder per identity, so that each one can be mounted
into its own container alone. Access control is ON by default in `docker compose up` and
`screwrail up`: the compose router container's one-shot init step runs
``screwrail acl --init DIR`` into one named volume per identity (`init_deployment`: kept when
already complete, owned by the service user, folders 0700, files 0600), and `screwrail up`
generates the same layout per run into a private temporary folder. The one explicit way to
turn it off is ``SCREWRAIL_ACCESS_CONTROL=off`` (`access_control_enabled`): the files are then
written without credentials or rules (``{}``) and the stack logs `OFF_WARNING`.

CLI (also ``python -m screwrail.runtime.access_control``):
``screwrail acl DIR [--robot R] [--services ...] [--tls-ca CA --tls-cert C --tls-key K]``;
``screwrail acl --init DIR [--owner UID:GID]`` (the compose init step).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import secrets
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from schemas.keys import ANY_SERVICE, KEYS, PREFIX, SERVICES
from screwrail.runtime.environment import env

log = logging.getLogger(__name__)

ROUTER_USER = "router"
GROUPINGS: dict[str, tuple[str, ...]] = {"simulator_controller": ("simulator", "controller")}
"""Identities of processes that host several services' stages (the real-time grouping runs
the controller's stage in the simulator's loop): each may publish what its members may. A
split stack's simulator still may not publish ``cmd/torque``."""
IDENTITIES: tuple[str, ...] = (*SERVICES, *GROUPINGS)
"""Every identity a deployment holds: the services, then the groupings."""
ALL_KEYS = f"{PREFIX}/**"
ACCESS_CONTROL_VARIABLE = "SCREWRAIL_ACCESS_CONTROL"
"""``on`` (the default, also when unset or empty) or ``off``: the one switch."""
OFF_WARNING = (
    f"{ACCESS_CONTROL_VARIABLE}=off: Zenoh access control is OFF; the router accepts "
    "sessions without credentials, and any process that reaches it can publish cmd/torque")


@dataclass(frozen=True)
class TlsFiles:
    """PEM files for Zenoh's TLS link (``tls/host:port`` endpoints).

    root_ca: the CA that signed the router's (and, with mTLS, the clients') certificates.
    certificate, private_key: this host's certificate chain and key (the router's for its
        listener; a client's for mTLS).
    mtls: require client certificates (mutual TLS) in addition to user/password.
    """

    root_ca: str
    certificate: str | None = None
    private_key: str | None = None
    mtls: bool = False


def publishers_by_service(services: Iterable[str] = IDENTITIES, robot: str = "*") -> dict[
        str, tuple[str, ...]]:
    """identity -> the key expressions it may publish on (from KEYS' ``publishers``; a
    grouping's are its members')."""
    own: dict[str, list[str]] = {s: [] for s in SERVICES}
    for spec in KEYS:
        for pub in spec.publishers:
            for svc in own if pub == ANY_SERVICE else [pub] if pub in own else []:
                suffix = spec.suffix.replace("{service}", svc)
                own[svc].append(f"{PREFIX}/{robot}/{suffix}")
    out: dict[str, tuple[str, ...]] = {}
    for s in services:
        members = GROUPINGS.get(s, (s,))
        out[s] = tuple(k for m in members for k in own.get(m, ()))
    return out


def acl_config(services: Iterable[str] = IDENTITIES, robot: str = "*") -> dict[str, Any]:
    """The router's ``access_control`` block (see the module docstring)."""
    services = tuple(services)
    pubs = publishers_by_service(services, robot)
    rules: list[dict[str, Any]] = [
        {"id": "subscribe_all", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_subscriber"], "key_exprs": [ALL_KEYS]},
        {"id": "receive_all", "permission": "allow", "flows": ["egress"],
         "messages": ["put"], "key_exprs": [ALL_KEYS]},
    ]
    subjects = [{"id": f"user_{s}", "usernames": [s]} for s in services]
    policies: list[dict[str, Any]] = [
        {"id": "everyone_reads", "rules": ["subscribe_all", "receive_all"],
         "subjects": [f"user_{s}" for s in services]},
    ]
    for s in services:
        if not pubs[s]:
            continue
        rules.append({"id": f"publish_{s}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put"], "key_exprs": list(pubs[s])})
        policies.append({"id": f"{s}_publishes", "rules": [f"publish_{s}"],
                         "subjects": [f"user_{s}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def _tls_block(tls: TlsFiles, listener: bool) -> dict[str, Any]:
    block: dict[str, Any] = {"root_ca_certificate": tls.root_ca}
    if tls.certificate and tls.private_key:
        if listener:
            block["listen_certificate"] = tls.certificate
            block["listen_private_key"] = tls.private_key
        elif tls.mtls:
            block["connect_certificate"] = tls.certificate
            block["connect_private_key"] = tls.private_key
    if tls.mtls:
        block["enable_mtls"] = True
    return block


def router_config(dictionary_file: str, router_password: str, services: Iterable[str] = IDENTITIES,
                  robot: str = "*", tls: TlsFiles | None = None) -> dict[str, Any]:
    """The router's Zenoh config: password dictionary + access control (+ TLS)."""
    transport: dict[str, Any] = {"auth": {"usrpwd": {
        "user": ROUTER_USER, "password": router_password, "dictionary_file": dictionary_file}}}
    if tls is not None:
        transport["link"] = {"tls": _tls_block(tls, listener=True)}
    return {"transport": transport, "access_control": acl_config(services, robot)}


def client_config(user: str, password: str, tls: TlsFiles | None = None) -> dict[str, Any]:
    """A service's Zenoh config: its credentials (+ TLS). Mode and endpoints are set by the
    node's own flags (screwrail.bus.ZenohSettings inserts them over this file)."""
    transport: dict[str, Any] = {"auth": {"usrpwd": {"user": user, "password": password}}}
    if tls is not None:
        transport["link"] = {"tls": _tls_block(tls, listener=False)}
    return {"transport": transport}


@dataclass(frozen=True)
class Deployment:
    """Files written by `write_deployment`."""

    directory: Path
    router: Path
    dictionary: Path
    clients: Mapping[str, Path]
    passwords: Mapping[str, str]

    def client(self, service: str) -> str:
        """Path of `service`'s config file (for --zenoh-config / ZENOH_CONFIG)."""
        return str(self.clients[service])


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)


def _folder(d: Path, user: str, per_service: bool) -> Path:
    if not per_service:
        return d
    sub = d / user
    sub.mkdir(mode=0o700, exist_ok=True)
    os.chmod(sub, 0o700)
    return sub


def deployment_paths(directory: str | Path, services: Iterable[str] = IDENTITIES,
                     per_service: bool = False) -> tuple[Path, Path, dict[str, Path]]:
    """(router file, dictionary, service -> file) of a deployment in `directory`."""
    d = Path(directory)
    rdir = d / ROUTER_USER if per_service else d
    clients = {s: (d / s if per_service else d) / f"{s}.json5" for s in services}
    return rdir / "router.json5", rdir / "credentials.txt", clients


def write_deployment(directory: str | Path, services: Iterable[str] = IDENTITIES, robot: str = "*",
                     tls: TlsFiles | None = None,
                     passwords: Mapping[str, str] | None = None,
                     per_service: bool = False) -> Deployment:
    """Write router.json5, credentials.txt and <service>.json5 (mode 0600) into `directory`
    (with `per_service`, each identity's files in a folder of its own, mode 0700).

    Passwords are random (``secrets.token_urlsafe``) unless given; every file holds secrets:
    copy each service's file only to the machine that runs it.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    services = tuple(services)
    unknown = sorted(set(services) - set(IDENTITIES))
    if unknown:
        raise ValueError(f"unknown services {unknown}; known: {list(IDENTITIES)}")
    pw = {s: secrets.token_urlsafe(18) for s in (*services, ROUTER_USER)}
    pw.update(passwords or {})
    for user, p in pw.items():
        if ":" in user or "\n" in user or "\n" in p:
            raise ValueError(f"user {user!r} or its password contains ':' or a newline")
    router, dictionary, clients = deployment_paths(d, services, per_service)
    for user in (ROUTER_USER, *services):
        _folder(d, user, per_service)
    _write_private(dictionary, "".join(f"{s}:{pw[s]}\n" for s in services))
    cfg = router_config(str(dictionary.resolve()), pw[ROUTER_USER], services, robot, tls)
    _write_private(router, json.dumps(cfg, indent=2) + "\n")
    for s in services:
        _write_private(clients[s], json.dumps(client_config(s, pw[s], tls), indent=2) + "\n")
    return Deployment(d, router, dictionary, clients, pw)


def write_open_deployment(directory: str | Path, services: Iterable[str] = IDENTITIES,
                          per_service: bool = False) -> Deployment:
    """The same files without credentials or rules (``{}``): access control off. The stale
    password dictionary of an earlier deployment is removed."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    services = tuple(services)
    router, dictionary, clients = deployment_paths(d, services, per_service)
    for user in (ROUTER_USER, *services):
        _folder(d, user, per_service)
    dictionary.unlink(missing_ok=True)
    for path in (router, *clients.values()):
        _write_private(path, "{}\n")
    return Deployment(d, router, dictionary, clients, {})


def access_control_enabled(environ: Mapping[str, str] = os.environ) -> bool:
    """`ACCESS_CONTROL_VARIABLE`: unset, empty or ``on`` -> True; ``off`` -> False; anything
    else is an error (a typo must not turn it off, nor be taken for on silently)."""
    value = env(ACCESS_CONTROL_VARIABLE, environ).strip().lower()
    if value in ("", "on"):
        return True
    if value == "off":
        return False
    raise ValueError(f"{ACCESS_CONTROL_VARIABLE}={environ[ACCESS_CONTROL_VARIABLE]!r}: "
                     "expected 'on' or 'off'")


def _complete(directory: Path, services: tuple[str, ...]) -> Deployment | None:
    """The per-service deployment already in `directory` when it is whole and consistent
    (the router's rules on, every service's password in its dictionary), else None."""
    router, dictionary, clients = deployment_paths(directory, services, per_service=True)
    try:
        cfg = json.loads(router.read_text())
        if not cfg["access_control"]["enabled"]:
            return None
        pw = {ROUTER_USER: str(cfg["transport"]["auth"]["usrpwd"]["password"])}
        table = dict(line.split(":", 1) for line in dictionary.read_text().splitlines() if line)
        for s in services:
            usrpwd = json.loads(clients[s].read_text())["transport"]["auth"]["usrpwd"]
            if usrpwd["user"] != s or table.get(s) != usrpwd["password"]:
                return None
            pw[s] = str(usrpwd["password"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return Deployment(directory, router, dictionary, clients, pw)


def _chown_tree(directory: Path, owner: tuple[int, int]) -> None:
    for sub in sorted(p for p in directory.iterdir() if p.is_dir()):
        os.chown(sub, *owner)
        for f in sub.iterdir():
            os.chown(f, *owner)


def init_deployment(directory: str | Path, enabled: bool, services: Iterable[str] = IDENTITIES,
                    owner: tuple[int, int] | None = None) -> tuple[Deployment, bool]:
    """The compose init step: a per-service deployment in `directory` (each identity's
    folder may be a volume of its own). With `enabled`, a complete one already there is kept
    (a restart does not change passwords under running services), else one is generated;
    without, open files are written. Folders and files go to `owner` (uid, gid) when given.
    Returns (the deployment, whether it was written now)."""
    d = Path(directory)
    services = tuple(services)
    kept = _complete(d, services) if enabled else None
    if kept is not None:
        dep, written = kept, False
    elif enabled:
        dep, written = write_deployment(d, services, per_service=True), True
    else:
        dep, written = write_open_deployment(d, services, per_service=True), True
    if owner is not None:
        _chown_tree(d, owner)
    return dep, written


def config_variables(dep: Deployment) -> dict[str, str]:
    """The compose variables ``ZENOH_CONFIG_<SERVICE>`` (and ``_ROUTER``) naming `dep`'s files."""
    out = {f"ZENOH_CONFIG_{ROUTER_USER.upper()}": str(dep.router)}
    out |= {f"ZENOH_CONFIG_{s.upper()}": str(p) for s, p in dep.clients.items()}
    return out


# ---- CLI ------------------------------------------------------------------------------


def _owner(text: str) -> tuple[int, int]:
    uid, sep, gid = text.partition(":")
    try:
        return int(uid), int(gid if sep else uid)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--owner {text!r}: expected UID:GID") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("directory", type=Path, help="where to write the config files")
    parser.add_argument("--init", action="store_true",
                        help="the compose init step: one folder per identity, a complete "
                        f"deployment kept, {ACCESS_CONTROL_VARIABLE}=off honoured")
    parser.add_argument("--owner", type=_owner, default=None, metavar="UID:GID",
                        help="with --init: owner of the folders and files written")
    parser.add_argument("--robot", default="*", help="restrict the rules to one robot id")
    parser.add_argument("--services", nargs="+", default=list(IDENTITIES), choices=IDENTITIES)
    parser.add_argument("--tls-ca", default=None, help="root CA (PEM): enables TLS settings")
    parser.add_argument("--tls-cert", default=None, help="certificate (PEM) of the router")
    parser.add_argument("--tls-key", default=None, help="private key (PEM) of the router")
    parser.add_argument("--mtls", action="store_true", help="require client certificates")


def run(args: argparse.Namespace) -> int:
    if args.init:
        try:
            enabled = access_control_enabled()
        except ValueError as exc:
            log.error("%s", exc)
            return 2
        dep, written = init_deployment(args.directory, enabled, args.services, args.owner)
        if not enabled:
            log.warning("%s", OFF_WARNING)
        log.info("%s %s deployment in %s (one folder per identity: %s)",
                 "wrote" if written else "kept", "an access-controlled" if enabled else "an open",
                 dep.directory, ", ".join((ROUTER_USER, *dep.clients)))
        return 0
    tls = None
    if args.tls_ca:
        tls = TlsFiles(args.tls_ca, args.tls_cert, args.tls_key, args.mtls)
    dep = write_deployment(args.directory, args.services, args.robot, tls)
    log.info("wrote %s, %s and %d service configs to %s", dep.router.name, dep.dictionary.name,
             len(dep.clients), dep.directory)
    return 0


def register(subparsers: Any) -> None:
    """Add ``acl`` to the `screwrail` CLI."""
    p = subparsers.add_parser("acl", help="write Zenoh access-control + credential configs")
    add_arguments(p)
    p.set_defaults(handler=run)


def build_parser() -> argparse.ArgumentParser:
    """The parser of `screwrail acl` / ``python -m screwrail.runtime.access_control``."""
    parser = argparse.ArgumentParser(prog="screwrail acl", description=__doc__.split("\n")[0])
    add_arguments(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    """``python -m screwrail.runtime.access_control DIR ...``: the same as `screwrail acl`."""
    parser = build_parser()
    logging.basicConfig(level=logging.INFO, format="%(name)s %(levelname)s %(message)s")
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
