"""Process runtime: lifecycle, one config model per process, the Zenoh adapter and the
session helpers.

May import: agent.wire, agent.scenario, agent.jit, agent.arrays; zenoh.
"""
