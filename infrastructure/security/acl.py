"""Router access control generated from the fleet list, and the zenoh configs that use it.

``kv2x acl FLEET [--out FILE]`` prints (or writes) the router's ``access_control`` JSON5 for a
``fleet.json`` (or a PKI directory holding one, see :mod:`infrastructure.security.pki`).
``kv2x acl --dev-usrpwd DIR [--fleet N] [--network NAME]`` writes a development setup without
certificates: a user/password dictionary, ``router.json5`` and one client ``<name>.json5`` per
identity, with the same ACL keyed by user names instead of certificate common names.

Policy (``default_permission: deny``; ``P = kv2x/<network>``):

=============  ===========================================================================
identity       may put (ingress)                     may subscribe to (and receive)
=============  ===========================================================================
vehicle-<v>    ``P/phase/*/<v>``, ``P/cmd/<v>``,     ``P/state/<v>``, ``P/phase/**``,
               ``P/slot_request/*/<v>``,             ``P/spat/**``, ``P/aggregate/**``,
               ``P/slot_confirm/*/<v>``,             ``P/misbehaviour/*``, ``P/proxy/*``,
               ``P/slot_release/*/<v>``              ``P/etsi/**`` (SPATEM, MAPEM),
                                                     ``P/slot_grant/*/<v>``,
                                                     ``P/slot_deny/*/<v>``,
                                                     ``P/slot_revoke/*/<v>``
plant          ``P/state/*``, ``P/misbehaviour/*``,  ``P/cmd/*``, ``P/phase/**``,
               ``P/proxy/*``, ``P/wave_tick/*/plant``,  ``P/wave_ack/*/plant``
               ``P/wave_admit/*/plant``
spat           ``P/spat/*``, ``P/etsi/*/*`` (and     ``P/phase/**``, ``P/aggregate/**``,
               replies to queries on ``P/spat/**``,  ``P/slot_grant/plant/*``,
               ``P/etsi/**``)                        ``P/slot_revoke/plant/*``
rsu            ``P/aggregate/*``,                    ``P/phase/**``, ``P/spat/**``,
               ``P/slot_grant/*/*``,                 ``P/state/*``, ``P/misbehaviour/*``,
               ``P/slot_deny/*/*``,                  ``P/slot_request/*/*``,
               ``P/slot_revoke/*/*``,                ``P/slot_confirm/*/*``,
               ``P/wave_ack/*/*`` (and the           ``P/slot_release/*/*``,
               ``P/design`` queryable)               ``P/wave_tick/*/*``, ``P/wave_admit/*/*``
=============  ===========================================================================

Slot keys are ``P/<kind>/<manager>/<vehicle>`` (:func:`agent.wire.slot_key`). A vehicle may
send requests, confirms and releases only under its own vehicle id and hears only the answers
(grants, denials, revocations) addressed to it; no vehicle may put an answer. The plant node
grants nothing: under ``kuramoto-slots`` it asks the roadside wave-slot manager in lockstep
(:mod:`simulator_bridge.plant_process.wave_link`; keys ``P/wave_<tick|admit|ack>/<manager>/
<plant>``), only under its own name as the plant id (``PlantConfig.plant_id`` must be the
identity's name under the ACL), and hears only the answers to it. The roadside slot managers
(``kv2x slots``, :mod:`infrastructure.slots.manager_node`, and the wave-slot manager,
:mod:`infrastructure.slots.wave_node`) run as ``rsu``, the one roadside
identity, which holds no per-manager name: it may answer under any manager id (and declare the
managers' tokens ``P/alive/slots/*``).

Everyone known may declare its own liveliness token ``P/alive/<role>/<id>`` (a vehicle only
``P/alive/agent/<v>``), watch ``P/alive/**``, query ``P/design``, ``P/spat/**`` and
``P/etsi/**``, and see which subscribers and queryables exist under ``P/**`` (publishers need
that to send at all). An unknown certificate or user matches no subject and gets nothing.

The ACL matches a message when a rule's key expression *includes* the message's key (zenoh's
``nodes_including``), so a subscription on ``P/phase/**`` needs a rule on ``P/phase/**``.
"""

from __future__ import annotations

import argparse
import json
import secrets
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from agent.runtime.process import Subcommand
from agent.wire.keys import SLOT_TO_AGENT, SLOT_TO_MANAGER, KeyKind
from infrastructure.security.fleet import Fleet, Identity, PkiError, Role, load_fleet, make_fleet

__all__ = [
    "DEFAULT_PORT",
    "access_control",
    "client_config",
    "dump_json5",
    "main",
    "register",
    "router_config",
    "write_usrpwd_dev",
    "write_zenoh_configs",
]

DEFAULT_PORT = 7447
Mode = Literal["cert", "usrpwd"]

_ALIVE_ROLE = {Role.VEHICLE: "agent", Role.PLANT: "plant", Role.SPAT: "spat", Role.RSU: "rsu"}
SLOT_MANAGER_ALIVE_ROLE = "slots"
"""The liveliness role of a roadside slot manager (``infrastructure.slots.manager_node``)."""


def _rule(
    rid: str, messages: Sequence[str], flows: Sequence[str], key_exprs: Sequence[str]
) -> dict[str, Any]:
    return {
        "id": rid,
        "permission": "allow",
        "messages": list(messages),
        "flows": list(flows),
        "key_exprs": list(key_exprs),
    }


def _serves(n: str, key_expr: str) -> list[dict[str, Any]]:
    """Rules of identity ``n`` serving a queryable on ``key_expr`` (declare, reply, queries)."""
    return [
        _rule(f"{n}:queryable", ["declare_queryable", "reply"], ["ingress"], [key_expr]),
        _rule(f"{n}:queries", ["query"], ["egress"], [key_expr]),
    ]


def _slot_keys(
    p: str, kinds: Sequence[KeyKind], manager: str, vehicle: str
) -> list[str]:
    """``P/<kind>/<manager>/<vehicle>`` for each slot ``kind`` (chunks may be ``*``)."""
    return [f"{p}/{k.value}/{manager}/{vehicle}" for k in kinds]


def _own_rules(ident: Identity, p: str, plants: Sequence[str] = ()) -> list[dict[str, Any]]:
    """Rules specific to one identity (what it may put, subscribe to and receive); ``plants``:
    the plant identities' names (the managers whose grants the SPaT broadcaster hears)."""
    n = ident.name
    v = ident.vehicle_id
    if ident.role is Role.VEHICLE and not v:
        raise ValueError(f"identity {n!r} is a vehicle without a vehicle_id")
    alive = f"{p}/alive/{_ALIVE_ROLE[ident.role]}/{v if ident.role is Role.VEHICLE else '*'}"
    rules = [_rule(f"{n}:token", ["liveliness_token"], ["ingress"], [alive])]
    if ident.role is Role.VEHICLE:
        assert v is not None
        puts = [f"{p}/phase/*/{v}", f"{p}/cmd/{v}", *_slot_keys(p, SLOT_TO_MANAGER, "*", v)]
        subs = [f"{p}/state/{v}", f"{p}/phase/**", f"{p}/spat/**", f"{p}/aggregate/**",
                f"{p}/misbehaviour/*", f"{p}/proxy/*", f"{p}/etsi/**",
                *_slot_keys(p, SLOT_TO_AGENT, "*", v)]
    elif ident.role is Role.PLANT:
        # the plant hosts the roadside misbehaviour detector and publishes the proxies of
        # vehicles without their agent (only it perceives them): only it may put either;
        # kuramoto-slots: it asks the roadside wave-slot manager in lockstep under its own
        # name as the plant id (ticks and admissions out, answers in); the grants are the
        # manager's (rsu), not the plant's
        puts = [f"{p}/state/*", f"{p}/misbehaviour/*", f"{p}/proxy/*",
                *_slot_keys(p, (KeyKind.WAVE_TICK, KeyKind.WAVE_ADMIT), "*", n)]
        subs = [f"{p}/cmd/*", f"{p}/phase/**", *_slot_keys(p, (KeyKind.WAVE_ACK,), "*", n)]
        # the plant serves the run's design (scenario + hash) that every process checks
        rules += _serves(n, f"{p}/design")
    elif ident.role is Role.SPAT:
        puts = [f"{p}/spat/*", f"{p}/etsi/*/*"]  # JSON SPaT; SPATEM and MAPEM (UPER)
        # kuramoto-slots: the lights follow the plant's grants (hears them, puts none)
        subs = [f"{p}/phase/**", f"{p}/aggregate/**",
                *(k for m in plants
                  for k in _slot_keys(p, (KeyKind.SLOT_GRANT, KeyKind.SLOT_REVOKE), m, "*"))]
        rules += _serves(n, f"{p}/spat/**") + _serves(f"{n}-etsi", f"{p}/etsi/**")
    else:  # RSU
        # the aggregator; the roadside slot managers (kv2x slots), under any manager id
        # and the wave-slot manager of kuramoto-slots (answers the plant's lockstep questions)
        puts = [f"{p}/aggregate/*", *_slot_keys(p, SLOT_TO_AGENT, "*", "*"),
                *_slot_keys(p, (KeyKind.WAVE_ACK,), "*", "*")]
        # the aggregator reads the plant's states for the step's active vehicles (and a slot
        # manager on the simulation clock the states' times)
        subs = [f"{p}/phase/**", f"{p}/spat/**", f"{p}/state/*", f"{p}/misbehaviour/*",
                *_slot_keys(p, SLOT_TO_MANAGER, "*", "*"),
                *_slot_keys(p, (KeyKind.WAVE_TICK, KeyKind.WAVE_ADMIT), "*", "*")]
        rules += _serves(n, f"{p}/design")
        rules.append(_rule(f"{n}:slots-token", ["liveliness_token"], ["ingress"],
                           [f"{p}/alive/{SLOT_MANAGER_ALIVE_ROLE}/*"]))
    rules.append(_rule(f"{n}:put", ["put", "delete"], ["ingress"], puts))
    rules.append(_rule(f"{n}:sub", ["declare_subscriber"], ["ingress"], subs))
    rules.append(_rule(f"{n}:rx", ["put", "delete"], ["egress"], subs))
    return rules


def _common_rules(p: str) -> list[dict[str, Any]]:
    return [
        _rule(
            "common:in",
            ["declare_liveliness_subscriber", "liveliness_query"],
            ["ingress"],
            [f"{p}/alive/**"],
        ),
        _rule("common:query", ["query"], ["ingress"], [f"{p}/design", f"{p}/spat/**",
                                                      f"{p}/etsi/**"]),
        _rule("common:reply", ["reply"], ["egress"], [f"{p}/design", f"{p}/spat/**",
                                                      f"{p}/etsi/**", f"{p}/alive/**"]),
        _rule("common:tokens", ["liveliness_token"], ["egress"], [f"{p}/alive/**"]),
        _rule(
            "common:declarations",
            ["declare_subscriber", "declare_queryable"],
            ["egress"],
            [f"{p}/**"],
        ),
    ]


MESH_MESSAGES: tuple[str, ...] = (
    "put", "delete", "declare_subscriber", "declare_queryable", "query", "reply",
    "liveliness_token", "declare_liveliness_subscriber", "liveliness_query",
)
"""What a meshed router forwards for its own clients (every message type, both flows)."""


def access_control(fleet: Fleet, mode: Mode = "cert", *, mesh: bool = False) -> dict[str, Any]:
    """The router's ``access_control`` section for ``fleet`` (subjects by certificate common
    name, or by user name in ``usrpwd`` mode).

    ``mesh``: the router is one of several meshed roadside routers, which connect to each other
    with the ``rsu`` certificate (the roadside unit's identity, the routers' own): the ``rsu``
    subject may then exchange every message type on ``P/**`` in both directions (rule
    ``rsu:mesh``), since each router forwards its own clients' traffic, already screened by its
    own ACL at their ingress. A process holding the ``rsu`` key is then as trusted as a router
    (it holds the router's key in any case)."""
    if mode not in ("cert", "usrpwd"):
        raise ValueError(f"mode {mode!r} is not 'cert' or 'usrpwd'")
    p = f"kv2x/{fleet.network}"
    rules = _common_rules(p)
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    common_ids = [r["id"] for r in rules]
    for ident in fleet.identities:
        own = _own_rules(ident, p, [i.name for i in fleet.by_role(Role.PLANT)])
        if mesh and ident.role is Role.RSU:
            own.append(_rule(f"{ident.name}:mesh", MESH_MESSAGES, ["ingress", "egress"],
                             [f"{p}/**"]))
        rules += own
        field = "cert_common_names" if mode == "cert" else "usernames"
        subjects.append({"id": ident.name, field: [ident.name]})
        if mode == "cert":
            subjects[-1]["link_protocols"] = ["tls"]
        policies.append(
            {
                "id": ident.name,
                "rules": [*common_ids, *(r["id"] for r in own)],
                "subjects": [ident.name],
            }
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _scouting_off() -> dict[str, Any]:
    return {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def _mtls(d: Path, ident: Identity, side: str) -> dict[str, Any]:
    """TLS settings for mutual authentication: the CA in ``d`` and ``ident``'s key and
    certificate as the ``side`` (``listen`` or ``connect``) ones."""
    return {
        "root_ca_certificate": str(d / "ca.pem"),
        f"{side}_private_key": str(d / ident.key_file),
        f"{side}_certificate": str(d / ident.cert_file),
        "enable_mtls": True,
        "verify_name_on_connect": True,
    }


def router_config(
    fleet: Fleet,
    pki_dir: str | Path,
    *,
    listen: Sequence[str] = (f"tls/0.0.0.0:{DEFAULT_PORT}",),
    connect: Sequence[str] = (),
    acl: bool = True,
) -> dict[str, Any]:
    """A router config: TLS listener with mutual authentication, scouting off, the fleet's ACL.

    ``pki_dir`` is the PKI directory *as the router process sees it* (e.g. ``/pki`` in a
    container); the config refers to ``ca.pem``, ``rsu.pem`` and ``rsu-key.pem`` there.
    ``connect``: the other routers of a mesh; the router connects to them with the same ``rsu``
    certificate and its ACL carries the mesh rule (:func:`access_control` ``mesh``).
    """
    d = Path(pki_dir)
    rsu = fleet.by_role(Role.RSU)[0]
    tls = _mtls(d, rsu, "listen")
    if connect:
        tls.update({k: v for k, v in _mtls(d, rsu, "connect").items() if k.startswith("connect")})
    conf: dict[str, Any] = {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "scouting": _scouting_off(),
        "transport": {"link": {"protocols": ["tls"], "tls": tls}},
    }
    if connect:
        conf["connect"] = {"endpoints": list(connect)}
    if acl:
        conf["access_control"] = access_control(fleet, "cert", mesh=bool(connect))
    return conf


def client_config(
    fleet: Fleet,
    name: str,
    pki_dir: str | Path,
    *,
    connect: Sequence[str] = (f"tls/router:{DEFAULT_PORT}",),
) -> dict[str, Any]:
    """A client config for identity ``name``: its certificate, the CA, TLS to the router."""
    ident = fleet.get(name)
    d = Path(pki_dir)
    return {
        "mode": "client",
        "connect": {"endpoints": list(connect)},
        "scouting": _scouting_off(),
        "transport": {"link": {"tls": _mtls(d, ident, "connect")}},
    }


def dump_json5(conf: dict[str, Any], comment: str = "") -> str:
    """A config as JSON5 text (plain JSON is JSON5), with an optional header comment."""
    head = "".join(f"// {line}\n" for line in comment.splitlines())
    return head + json.dumps(conf, indent=2) + "\n"


def write_zenoh_configs(
    fleet: Fleet,
    out_dir: str | Path,
    *,
    pki_dir: str | Path | None = None,
    router_host: str = "router",
    port: int = DEFAULT_PORT,
) -> list[Path]:
    """Write ``router.json5`` and ``<name>.json5`` (clients) into ``out_dir``; return the paths.

    ``pki_dir`` is the directory the processes read the certificates from (default
    ``out_dir``, absolute).
    """
    out = Path(out_dir)
    d = Path(pki_dir) if pki_dir is not None else out.resolve()
    written = []
    path = out / "router.json5"
    path.write_text(
        dump_json5(
            router_config(fleet, d, listen=[f"tls/0.0.0.0:{port}"]),
            "kv2x router (roadside unit): mTLS listener and ACL, generated by kv2x pki init",
        ),
        encoding="utf-8",
    )
    written.append(path)
    for ident in fleet.identities:
        if ident.role is Role.RSU:
            continue
        path = out / f"{ident.name}.json5"
        path.write_text(
            dump_json5(
                client_config(fleet, ident.name, d, connect=[f"tls/{router_host}:{port}"]),
                f"zenoh client config of {ident.name} ({ident.role.value}), mTLS",
            ),
            encoding="utf-8",
        )
        written.append(path)
    return written


def write_usrpwd_dev(
    fleet: Fleet,
    out_dir: str | Path,
    *,
    router_host: str = "router",
    port: int = DEFAULT_PORT,
    listen: Sequence[str] | None = None,
) -> dict[str, str]:
    """Development mode without certificates: user/password authentication over TCP.

    Writes ``usrpwd.txt`` (``user:password`` lines, mode 0600), ``router.json5`` and one
    ``<name>.json5`` per identity; returns the generated passwords by user name. Passwords
    travel in clear over TCP: for a lab network only.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    passwords = {
        i.name: secrets.token_urlsafe(18) for i in fleet.identities if i.role is not Role.RSU
    }
    dictionary = out / "usrpwd.txt"
    dictionary.touch(mode=0o600)
    dictionary.write_text("".join(f"{u}:{pw}\n" for u, pw in passwords.items()), encoding="utf-8")
    router = {
        "mode": "router",
        "listen": {"endpoints": list(listen or [f"tcp/0.0.0.0:{port}"])},
        "scouting": _scouting_off(),
        "transport": {"auth": {"usrpwd": {"dictionary_file": str(dictionary.resolve())}}},
        "access_control": access_control(fleet, "usrpwd"),
    }
    (out / "router.json5").write_text(
        dump_json5(router, "kv2x router, DEV mode: user/password auth over TCP and the ACL"),
        encoding="utf-8",
    )
    for user, pw in passwords.items():
        conf = {
            "mode": "client",
            "connect": {"endpoints": [f"tcp/{router_host}:{port}"]},
            "scouting": _scouting_off(),
            "transport": {"auth": {"usrpwd": {"user": user, "password": pw}}},
        }
        p = out / f"{user}.json5"
        p.touch(mode=0o600)
        p.write_text(dump_json5(conf, f"zenoh client config of {user}, DEV mode"),
                     encoding="utf-8")
    return passwords


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def _run(args: argparse.Namespace) -> int:
    try:
        if args.dev_usrpwd:
            fleet = (
                load_fleet(args.fleet_file)
                if args.fleet_file
                else make_fleet(args.fleet, args.network)
            )
            users = write_usrpwd_dev(fleet, args.dev_usrpwd)
            print(f"kv2x acl: {len(users)} users and configs in {args.dev_usrpwd} (DEV mode)")
            return 0
        if not args.fleet_file:
            print("kv2x acl: error: give FLEET or --dev-usrpwd DIR", file=sys.stderr)
            return 2
        text = dump_json5(
            {"access_control": access_control(load_fleet(args.fleet_file))},
            "kv2x router access control, generated from the fleet list",
        )
    except (PkiError, ValueError, OSError) as exc:
        print(f"kv2x acl: error: {exc}", file=sys.stderr)
        return 2
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    return 0


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("fleet_file", nargs="?", metavar="FLEET",
                   help="fleet.json or a PKI directory (from kv2x pki init)")
    p.add_argument("--out", metavar="FILE.json5", help="write the access_control here")
    p.add_argument("--dev-usrpwd", metavar="DIR",
                   help="write a user/password development setup (no TLS) into DIR")
    p.add_argument("--fleet", type=int, default=12, metavar="N",
                   help="vehicles for --dev-usrpwd without FLEET (default 12)")
    p.add_argument("--network", default="kv2x", help="network id for --dev-usrpwd (default kv2x)")


COMMAND = Subcommand(
    "acl", "Generate the router's access control.",
    "generate the router's access control from the fleet list",
    _add_arguments, _run,
)
build_parser, register, main = COMMAND.entry_points(__name__)
