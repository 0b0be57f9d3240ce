"""Kuramoto coordination (paper Section II.A-B): phase mapping, order parameter, Kuramoto step,
spacing reset, communication topologies and local mean fields.

May import: agent.jit, agent.arrays.
"""
