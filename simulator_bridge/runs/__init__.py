"""Runs: a scenario in-process under one controller (``simulator_bridge.runs.simulate``), baseline
tuning and demand sweeps.

May import: agent, infrastructure, .plant, .baselines, .evaluation, .competitors.
"""
