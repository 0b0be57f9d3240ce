"""Scenario files: frozen pydantic models (grid, design, body, demand, stepping, controllers),
presets and their canonical JSON with a content hash.

May import: agent.tracker (its settings model), agent.arrays.
"""
