"""Plants, baselines, SUMO, evaluation and reports: what runs the method in simulation.

Subpackages, lowest first: ``plant``, ``baselines``, ``evaluation``, ``runs``, ``sumo``, ``report``,
``plant_process``. May import: agent, infrastructure; never ``kv2x``.
"""
