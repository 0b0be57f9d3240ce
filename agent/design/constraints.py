"""The servicing and continuity constraints of a grid network (paper Section II.B, eqs. servicing
and continuity) as linear relations between segment offsets modulo ``2 pi``."""

from __future__ import annotations

from dataclasses import dataclass

from agent.coordination.phase import continuity_separation_rad, servicing_separation_rad
from agent.design.network import Network


@dataclass(frozen=True)
class Constraint:
    """``phi[b] - phi[a] == value (mod 2 pi)`` between two segments."""

    kind: str  # "continuity" | "servicing"
    intersection: str
    seg_a: int
    seg_b: int
    value_rad: float


def constraints(net: Network, wavelength_m: float) -> list[Constraint]:
    """All servicing and continuity constraints of a network (uniform wavelength)."""
    out: list[Constraint] = []
    lam = wavelength_m
    for inter in net.intersections:
        for m, down in net.straight_movements(inter):
            # Continuity (eq. continuity, our signed convention): the upstream stop line has the
            # same phase mod 2 pi in both mappings: phi_u = phi_d - 2 pi (L_d + box) / lambda.
            sep = float(continuity_separation_rad(down.length_m + m.length_m, lam))
            out.append(Constraint("continuity", inter.id, m.from_segment, m.to_segment, sep))
        # Servicing (eq. servicing): phi_3 - phi_1 = 2 pi (A1C/lambda - B3C/lambda) - pi.
        a1c = b3c = inter.box_m / 2.0
        sep = float(servicing_separation_rad(a1c, b3c, lam))
        out.append(Constraint("servicing", inter.id, inter.approach_h, inter.approach_v, sep))
    return out
