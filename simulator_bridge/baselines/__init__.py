"""Human-driver baselines: Gipps drivers under fixed-time and actuated lights, signal plans
(Webster, offsets).

May import: agent, .plant.
"""
