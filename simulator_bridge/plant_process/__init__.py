"""The bundled plant as a Zenoh node (``kv2x plant``): lockstep parts and the roadside
misbehaviour monitor.

May import: agent, infrastructure, .plant, .baselines, .evaluation, .competitors, .runs.
"""
