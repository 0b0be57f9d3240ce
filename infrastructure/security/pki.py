"""Local PKI for mutual TLS between the roadside router and its clients: ``kv2x pki init``.

``kv2x pki init DIR [--fleet N] [--network NAME] [--router-host HOST ...] [--mount-dir PATH]
[--days D] [--force]``

writes into ``DIR``

* ``ca.pem`` / ``ca-key.pem``: a self-signed CA (EC P-256),
* ``<name>.pem`` / ``<name>-key.pem`` for every identity of the fleet: the roadside unit
  ``rsu`` (the router's server certificate; SANs ``router``, ``localhost``, ``127.0.0.1`` and
  every ``--router-host``), the plant ``plant``, the SPaT broadcaster ``spat`` and one
  ``vehicle-<id>`` per vehicle (ids ``0..N-1``, as the plant numbers them),
* ``fleet.json``: the identities (name = certificate common name, role, vehicle id) that
  :mod:`infrastructure.security.acl` turns into the router's access control,
* ``router.json5`` (TLS listener with mTLS and the ACL) and ``<name>.json5`` (a client config
  with its own certificate) via :func:`infrastructure.security.acl.write_zenoh_configs`.

Private keys are PKCS#8 PEM files readable by their owner only (mode 0600). Every certificate is
both a TLS server and client certificate (EKU serverAuth + clientAuth) with its common name as a
DNS SAN, so any identity may also listen (a peer-to-peer deployment).

Uses the ``cryptography`` package; this module imports it lazily so the rest of
``infrastructure`` imports cleanly without it.
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agent.runtime.process import Subcommand
from infrastructure.security.fleet import (
    FLEET_FILE,
    Fleet,
    Identity,
    PkiError,
    Role,
    load_fleet,
    make_fleet,
    vehicle_name,
)

__all__ = [
    "FLEET_FILE",
    "Fleet",
    "Identity",
    "PkiError",
    "Role",
    "init_pki",
    "load_fleet",
    "main",
    "make_ca",
    "make_fleet",
    "register",
    "vehicle_name",
]

ROUTER_SANS: tuple[str, ...] = ("router", "localhost", "127.0.0.1")
"""Names the router's certificate is valid for by default (compose service name, loopback)."""


# --------------------------------------------------------------------------------------------
# Certificates
# --------------------------------------------------------------------------------------------


def _name(common_name: str) -> Any:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "kuramoto-v2x"),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name),
        ]
    )


def _key_pem(key: Any) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
    )


def _cert_pem(cert: Any) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return bytes(cert.public_bytes(serialization.Encoding.PEM))


def _builder(subject: Any, issuer: Any, key: Any, days: int, *, ca: bool) -> Any:
    """A certificate builder for ``key``: names, serial, validity from 5 minutes ago for
    ``days`` days, basic constraints and key usage (signing certificates and CRLs if ``ca``)."""
    from cryptography import x509

    now = dt.datetime.now(dt.UTC)
    return (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(issuer)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(
            x509.BasicConstraints(ca=ca, path_length=0 if ca else None), critical=True
        )
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=ca,
                crl_sign=ca,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
    )


def make_ca(common_name: str = "kv2x-ca", days: int = 365) -> tuple[Any, Any]:
    """A new self-signed CA: ``(private key, certificate)``."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec

    key = ec.generate_private_key(ec.SECP256R1())
    name = _name(common_name)
    cert = (
        _builder(name, name, key, days, ca=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def issue(
    ca_key: Any, ca_cert: Any, common_name: str, sans: Sequence[str] = (), days: int = 365
) -> tuple[Any, Any]:
    """A leaf certificate for ``common_name`` signed by the CA: ``(private key, certificate)``.

    ``sans`` are DNS names or IP addresses (the common name is always a DNS SAN).
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID

    key = ec.generate_private_key(ec.SECP256R1())
    alt: list[x509.GeneralName] = []
    seen: set[str] = set()
    for san in (common_name, *sans):
        if san in seen:
            continue
        seen.add(san)
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(san)))
        except ValueError:
            alt.append(x509.DNSName(san))
    cert = (
        _builder(_name(common_name), ca_cert.subject, key, days, ca=False)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(x509.SubjectAlternativeName(alt), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
            critical=False,
        )
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


def _write(path: Path, data: bytes, *, private: bool) -> None:
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    tmp.replace(path)


def init_pki(
    out_dir: str | Path,
    n_vehicles: int,
    *,
    network: str = "kv2x",
    router_hosts: Sequence[str] = (),
    days: int = 365,
    force: bool = False,
    ca_name: str = "kv2x-ca",
    zenoh_configs: bool = True,
    mount_dir: str | Path | None = None,
) -> Fleet:
    """Create the CA, one certificate per identity and ``fleet.json`` in ``out_dir``.

    Refuses (:class:`PkiError`) to overwrite an existing ``ca-key.pem`` unless ``force``.
    With ``zenoh_configs`` also writes ``router.json5`` and one ``<name>.json5`` client config
    per identity (:func:`infrastructure.security.acl.write_zenoh_configs`), whose certificate paths
    are
    under ``mount_dir`` (where the processes see ``out_dir``, e.g. ``/pki`` in a container;
    default ``out_dir`` itself) and whose clients connect to the first of ``router_hosts``
    (default ``router``, the compose service name).
    """
    try:
        import cryptography  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise PkiError("kv2x pki needs the 'cryptography' package") from exc
    if days <= 0:
        raise PkiError(f"--days {days}: need > 0")
    fleet = make_fleet(n_vehicles, network)
    out = Path(out_dir)
    if (out / "ca-key.pem").exists() and not force:
        raise PkiError(f"{out / 'ca-key.pem'} exists; use --force to replace the PKI")
    try:
        out.mkdir(parents=True, exist_ok=True)
        ca_key, ca_cert = make_ca(ca_name, days)
        _write(out / "ca-key.pem", _key_pem(ca_key), private=True)
        _write(out / "ca.pem", _cert_pem(ca_cert), private=False)
        for ident in fleet.identities:
            sans = (*ROUTER_SANS, *router_hosts) if ident.role is Role.RSU else ()
            key, cert = issue(ca_key, ca_cert, ident.name, sans, days)
            _write(out / ident.key_file, _key_pem(key), private=True)
            _write(out / ident.cert_file, _cert_pem(cert), private=False)
        _write(out / FLEET_FILE, json.dumps(fleet.to_json(), indent=1).encode(), private=False)
    except OSError as exc:
        raise PkiError(f"cannot write the PKI into {out}: {exc}") from exc
    if zenoh_configs:
        from infrastructure.security.acl import write_zenoh_configs

        write_zenoh_configs(
            fleet,
            out,
            pki_dir=mount_dir,
            router_host=router_hosts[0] if router_hosts else "router",
        )
    return fleet


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def _add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="pki_command", required=True, metavar="ACTION")
    q = sub.add_parser("init", help="create a CA and one certificate per fleet identity")
    q.add_argument("dir", metavar="DIR", help="output directory")
    q.add_argument("--fleet", type=int, default=12, metavar="N", help="vehicles (default 12)")
    q.add_argument("--network", default="kv2x", help="network id of the keys (default kv2x)")
    q.add_argument("--router-host", action="append", default=[], metavar="HOST",
                   help="extra DNS name or IP of the router's certificate (repeatable)")
    q.add_argument("--mount-dir", metavar="PATH",
                   help="DIR as the processes see it, for the generated zenoh configs (e.g. /pki)")
    q.add_argument("--days", type=int, default=365, help="validity [days] (default 365)")
    q.add_argument("--force", action="store_true", help="replace an existing PKI")


def _run(args: argparse.Namespace) -> int:
    try:
        fleet = init_pki(
            args.dir,
            args.fleet,
            network=args.network,
            router_hosts=args.router_host,
            days=args.days,
            force=args.force,
            mount_dir=args.mount_dir,
        )
    except (PkiError, ValueError) as exc:
        print(f"kv2x pki init: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"kv2x pki init: CA and {len(fleet.identities)} certificates "
        f"({len(fleet.by_role(Role.VEHICLE))} vehicles) in {args.dir}; router config "
        f"{Path(args.dir) / 'router.json5'}"
    )
    return 0


COMMAND = Subcommand(
    "pki", "Local PKI for mutual TLS.",
    "create the CA and certificates for mutual TLS",
    _add_arguments, _run,
)
# python -m runs the imported module, so Role is the same class infrastructure.security.acl compares
# with
build_parser, register, main = COMMAND.entry_points(
    __name__, run_module="infrastructure.security.pki"
)
