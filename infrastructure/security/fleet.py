"""The fleet of a PKI: its identities (roadside unit, vehicles, tools) and their roles, and
``fleet.json`` (:func:`load_fleet`). No cryptography here: :mod:`infrastructure.security.pki`
issues the certificates, :mod:`infrastructure.security.acl` turns the fleet into access control."""

from __future__ import annotations

import json
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

FLEET_FILE = "fleet.json"


class PkiError(RuntimeError):
    """The PKI directory cannot be written or read."""


class Role(StrEnum):
    """What an identity does in the system (decides its ACL)."""

    RSU = "rsu"
    """Roadside unit: the Zenoh router."""
    PLANT = "plant"
    SPAT = "spat"
    VEHICLE = "vehicle"


@dataclass(frozen=True, slots=True)
class Identity:
    """One certificate: ``name`` is its subject common name (and file stem)."""

    name: str
    role: Role
    vehicle_id: str | None = None

    @property
    def cert_file(self) -> str:
        return f"{self.name}.pem"

    @property
    def key_file(self) -> str:
        return f"{self.name}-key.pem"


@dataclass(frozen=True, slots=True)
class Fleet:
    """The identities of one deployment (what ``fleet.json`` holds)."""

    network: str
    identities: tuple[Identity, ...]

    def by_role(self, role: Role) -> list[Identity]:
        return [i for i in self.identities if i.role is role]

    def get(self, name: str) -> Identity:
        for ident in self.identities:
            if ident.name == name:
                return ident
        raise KeyError(name)

    def to_json(self) -> dict[str, Any]:
        return {
            "network": self.network,
            "identities": [
                {"name": i.name, "role": i.role.value, "vehicle_id": i.vehicle_id}
                for i in self.identities
            ],
        }


def vehicle_name(vehicle_id: str) -> str:
    """Certificate common name of a vehicle: ``vehicle-<id>``."""
    return f"vehicle-{vehicle_id}"


def make_fleet(n_vehicles: int, network: str = "kv2x") -> Fleet:
    """The identities of a fleet of ``n_vehicles`` (ids ``"0".."N-1"``) plus rsu, plant, spat."""
    from agent.wire import validate_id

    if n_vehicles < 0:
        raise ValueError(f"--fleet {n_vehicles}: need >= 0 vehicles")
    validate_id(network, "network id")
    ids = [
        Identity("rsu", Role.RSU),
        Identity("plant", Role.PLANT),
        Identity("spat", Role.SPAT),
    ]
    ids += [Identity(vehicle_name(str(i)), Role.VEHICLE, str(i)) for i in range(n_vehicles)]
    return Fleet(network, tuple(ids))


def _validate(fleet: Fleet) -> None:
    """Ids become key-expression chunks of ACL rules: a ``*`` would grant every vehicle's keys."""
    from agent.wire import validate_id

    validate_id(fleet.network, "network id")
    names = [i.name for i in fleet.identities]
    if len(set(names)) != len(names):
        raise ValueError("identity names must be unique")
    for ident in fleet.identities:
        validate_id(ident.name, "identity name")  # no / * $ # ? or whitespace
        if ident.role is Role.VEHICLE:
            validate_id(ident.vehicle_id or "", "vehicle id")
    if len(fleet.by_role(Role.RSU)) != 1:
        raise ValueError("a fleet has exactly one rsu (the router's identity)")


def load_fleet(path: str | Path) -> Fleet:
    """Read ``fleet.json`` (a file, or a PKI directory holding one)."""
    p = Path(path)
    if p.is_dir():
        p = p / FLEET_FILE
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        idents = tuple(
            Identity(str(d["name"]), Role(d["role"]), d.get("vehicle_id"))
            for d in data["identities"]
        )
        fleet = Fleet(str(data["network"]), idents)
        _validate(fleet)
        return fleet
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PkiError(f"cannot read fleet file {p}: {exc}") from exc
