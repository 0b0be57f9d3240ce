"""The agent process tracks with the in-process simulator's settings (a regression: the agent
once kept v_max = 15 m/s while the simulator used the speed limit); its batch of one vehicle runs
the numpy forms and never imports numba, a fleet runs the compiled kernels (agent.jit.compiled_for),
and the removed kernel switch is refused by name."""

from __future__ import annotations

import pytest

from agent.controller.factory import tracker_params as factory_tracker_params
from agent.jit import AVAILABLE, ONBOARD_MAX_N, compiled_for
from agent.onboard.control import tracker_params
from agent.scenario.model import PAPER, ScenarioError, scenario_from_mapping
from tests.helpers import assert_python_ok


def test_agent_tracker_settings_equal_the_simulator_s() -> None:
    agent, sim = tracker_params(PAPER), factory_tracker_params(PAPER)
    assert agent.v_max_mps == PAPER.speed_limit_mps == sim.v_max_mps
    assert agent == sim


def test_the_form_is_chosen_by_batch_size() -> None:
    assert AVAILABLE  # numba is a declared dependency
    assert not any(compiled_for(n) for n in range(ONBOARD_MAX_N + 1))
    assert compiled_for(ONBOARD_MAX_N + 1) and compiled_for(150)


@pytest.mark.parametrize("value", [True, False])
def test_a_scenario_with_the_removed_kernel_switch_is_refused_by_name(value: bool) -> None:
    with pytest.raises(ScenarioError, match=r"tracker\.compiled_kernels .*no longer a setting"):
        scenario_from_mapping({"tracker": {"compiled_kernels": value}})


def test_fallback_of_one_vehicle_imports_no_numba() -> None:
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from agent.onboard.control import tracker_params\n"
        "from agent.scenario.model import PAPER\n"
        "from agent.tracker.fallback import fallback_rollout\n"
        "u, traj = fallback_rollout(np.array([[-3.0, 9.0, 0.0]]), 10.0, None, "
        "tracker_params(PAPER))\n"
        "assert traj.shape[0] == 1 and np.isfinite(u).all()\n"
        "assert 'numba' not in sys.modules, 'numba imported'\n"
    )
    assert_python_ok(code)


def test_a_fleet_runs_the_compiled_kernels() -> None:
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from agent.tracker.batch import BatchTracker, TrackerParams\n"
        "n = 12\n"
        "t = np.linspace(0.5, 10.0, n)\n"
        "x = np.column_stack([-t * 10.0, np.full(n, 10.0), np.zeros(n)])\n"
        "BatchTracker(TrackerParams()).step(np.arange(n), x, t, 10.0)\n"
        "assert 'agent.tracker.plan_kernel' in sys.modules and 'numba' in sys.modules\n"
    )
    assert_python_ok(code)


def test_agent_controller_and_supervisor_step_without_numba() -> None:
    """The agent's stack (its tracker settings, a Supervisor built as agent.onboard.control builds
    it) runs a controller step with a leader (a batch of two) and the car-following rule without
    importing numba."""
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from dataclasses import replace\n"
        "from agent.onboard.control import tracker_params\n"
        "from agent.safety.box_gate import FleetStep\n"
        "from agent.controller.kuramoto import CoordinationParams, KuramotoController\n"
        "from agent.design.network_design import design\n"
        "from agent.scenario.model import PAPER\n"
        "from agent.safety.supervisor import Supervisor, scenario_supervisor_params\n"
        "dsg = design(PAPER)\n"
        "c = KuramotoController(CoordinationParams.from_design(dsg, 0.1), tracker_params(PAPER),\n"
        "                       dsg.offsets_rad)\n"
        "ids, seg = np.array([1, 2]), np.array([0, 0])\n"
        "state = np.array([[-65.0, 10.0, 0.0], [-70.0, 10.0, 0.0]])\n"
        "lead, lead_s = np.array([-1, 0]), np.array([np.nan, -65.0])  # 5 m < headway\n"
        "for _ in range(3):\n"
        "    out = c.step(ids, seg, state, np.array([True, True]), lead, lead_s,\n"
        "                 np.array([False, True]))\n"
        "sup = Supervisor(dsg.network, replace(scenario_supervisor_params(PAPER, dsg),\n"
        "                 admission=False, merge_projection=False), 4.0, 1.8)\n"
        "fleet = FleetStep(0.0, 0.1, ids, seg, np.full(2, -1), np.full(2, -1), state, lead,\n"
        "                  lead_s, [None, None])\n"
        "jerk, held = sup.step(fleet, np.array([0.0, 5.0]))\n"
        "assert jerk[1] < 5.0 and not held.any(), (jerk, held)\n"
        "assert 'numba' not in sys.modules, 'numba imported'\n"
    )
    assert_python_ok(code)
