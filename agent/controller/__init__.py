"""The paper's eight steps for a batch of vehicles (``agent.controller.kuramoto``), the plan bank,
per-segment speeds and the leader prediction.

May import: agent.coordination, agent.tracker, agent.design, agent.scenario, agent.safety,
agent.arrays,
agent.jit.
"""
