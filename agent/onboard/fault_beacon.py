"""TEST/FAULT INJECTION (``AgentConfig.fault``): the beacon a lying agent publishes instead of
its true phase (:func:`lying_beacon`); its own control keeps the true phase."""

from __future__ import annotations

import math

import msgspec

from agent import wire


def lying_beacon(
    msg: wire.PhaseMsg, fault: str, frozen: float | None
) -> tuple[wire.PhaseMsg, float | None]:
    """The beacon to publish instead of ``msg`` and the frozen phase to keep: ``frozen_phase``
    repeats the first lied phase with rate 0, ``phase_plus_pi`` shifts the phase by pi."""
    assert msg.phase_unwrapped_rad is not None
    if fault == "frozen_phase":
        if frozen is None:
            frozen = msg.phase_unwrapped_rad
        theta, omega = frozen, 0.0
    else:  # phase_plus_pi
        theta, omega = msg.phase_unwrapped_rad + math.pi, msg.omega_rad_s
    lie = msgspec.structs.replace(
        msg, phase_rad=theta, phase_unwrapped_rad=theta, omega_rad_s=omega
    )
    return lie, frozen
