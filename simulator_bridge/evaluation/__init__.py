"""Measurement: the episode loop shared by every plant, fuel and energy losses, safety monitors,
metrics and fair comparison.

May import: agent, infrastructure, .plant, .baselines.
"""
