"""Safety layers between the tracker and the actuator: the supervisor, safe following, box
admission, yielding to non-cooperating vehicles, entry metering, slot reservation, the half-wave
slot scheduler (``kuramoto-slots``), misbehaviour detection.

May import: agent.coordination, agent.tracker, agent.design, agent.scenario, agent.jit,
agent.arrays, agent.counters.
"""
