"""SUMO signal states from the SPaT windows of the Kuramoto mean phase (mixed traffic).

Group states come as :class:`~agent.wire.spat_model.MovementPhaseState` string enums; SUMO's
``rugGyYoO``
letters are built here only (:data:`SUMO_LETTER`), one per SUMO link index from the approach
axis of the link. Every state set is checked for two conflicting approaches both in a proceed
letter and read back from SUMO."""

from __future__ import annotations

from types import ModuleType

from agent.design.network import Axis
from agent.design.network_design import Design
from agent.scenario.model import Scenario
from agent.wire.spat_model import AMBER, GREEN, RED, STATE_BY_CODE, MovementPhaseState
from infrastructure.spat.plan import GROUP_H, GROUP_V, SpatNodeConfig, signal_specs, timing_params
from infrastructure.spat.windows import GroupWindow, SpatTimingParams, derive_windows, state_codes
from simulator_bridge.sumo.mixed_config import MIXED_SCENARIO_FILE, MixedConfig
from simulator_bridge.sumo.tools import SumoError

#: Our signal states -> SUMO link letters (built here only, never leave the bridge).
SUMO_LETTER: dict[MovementPhaseState, str] = {GREEN: "G", AMBER: "y", RED: "r"}
#: SUMO letters in which a vehicle may enter the junction.
SUMO_PROCEED = frozenset("GgyYs")
_GROUP_OF_AXIS = {int(Axis.HORIZONTAL): GROUP_H, int(Axis.VERTICAL): GROUP_V}


class SpatLights:
    """SUMO signal states from the SPaT windows of the mean phase (one string per tls)."""

    def __init__(
        self,
        dsg: Design,
        scenario: Scenario,
        link_axes: dict[str, list[int]],
        cfg: MixedConfig,
    ) -> None:
        node_cfg = SpatNodeConfig(amber_s=cfg.amber_s, min_green_s=cfg.min_green_s)
        self.timing: SpatTimingParams = timing_params(dsg, scenario, node_cfg)
        self.specs = signal_specs(dsg)
        self.windows: dict[str, dict[int, GroupWindow]] = {}
        for spec in self.specs:
            try:
                wins = derive_windows(spec, self.timing)
            except ValueError as err:
                raise SumoError(
                    f"no SPaT usable by human drivers for this design (lambda = "
                    f"{dsg.wavelength_m} m, green + amber = (lambda/2 - S)/v_d = "
                    f"{self.timing.safety_gap_s:.2f} s, amber {cfg.amber_s} s): {err}; use a "
                    f"longer wavelength, e.g. {MIXED_SCENARIO_FILE}"
                ) from None
            self.windows[spec.intersection_id] = {w.signal_group_id: w for w in wins}
        self.link_axes = {k: list(v) for k, v in link_axes.items()}
        missing = set(self.windows) - set(self.link_axes)
        if missing:
            raise SumoError(f"SUMO has no traffic light for intersections {sorted(missing)}")
        self.sets = 0
        self.conflicting_sets = 0
        self.readback_mismatches = 0
        self.changes: list[tuple[float, str, str]] = []
        self._last: dict[str, str] = {}

    def group_states(self, psi_rad: float) -> dict[str, dict[int, MovementPhaseState]]:
        """State of every signal group of every intersection at mean phase ``psi_rad``."""
        return {
            iid: {g: STATE_BY_CODE[int(state_codes(w, psi_rad))] for g, w in wins.items()}
            for iid, wins in self.windows.items()
        }

    def sumo_states(self, psi_rad: float) -> dict[str, str]:
        """SUMO ``rugGyYoO`` state string of every tls at mean phase ``psi_rad``."""
        out = {}
        for iid, groups in self.group_states(psi_rad).items():
            out[iid] = "".join(SUMO_LETTER[groups[_GROUP_OF_AXIS[a]]] for a in self.link_axes[iid])
        return out

    def conflicting(self, tls: str, state: str) -> bool:
        """True if links of both axes of ``tls`` are in a proceed letter in ``state``."""
        axes = {a for a, c in zip(self.link_axes[tls], state, strict=True) if c in SUMO_PROCEED}
        return len(axes) > 1

    def apply(self, mod: ModuleType, t_s: float, psi_rad: float) -> None:
        """Set every tls to the state of ``psi_rad`` (checked, read back, changes logged)."""
        tl = mod.trafficlight
        for tls, state in self.sumo_states(psi_rad).items():
            self.sets += 1
            if self.conflicting(tls, state):
                self.conflicting_sets += 1
            tl.setRedYellowGreenState(tls, state)
            if tl.getRedYellowGreenState(tls) != state:
                self.readback_mismatches += 1
            if self._last.get(tls) != state:
                self._last[tls] = state
                self.changes.append((round(t_s, 3), tls, state))

    def report(self) -> dict[str, object]:
        """Timing of the schedule and the checks of the states set."""
        tm = self.timing
        w = next(iter(self.windows.values()))[GROUP_H]
        omega = tm.omega_rad_s
        return {
            "cycle_s": round(tm.cycle_s, 4),
            "green_s": round(w.green_rad / omega, 4),
            "amber_s": round(w.amber_rad / omega, 4),
            "red_s": round(w.red_rad / omega, 4),
            "all_red_s": round((w.red_rad - w.green_rad - w.amber_rad) / omega / 2.0, 4),
            "states_set": self.sets,
            "conflicting_states_set": self.conflicting_sets,
            "readback_mismatches": self.readback_mismatches,
            "state_changes": len(self.changes),
        }


__all__ = [
    "SUMO_LETTER",
    "SUMO_PROCEED",
    "SpatLights",
]
