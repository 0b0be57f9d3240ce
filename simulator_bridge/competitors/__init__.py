"""Competitors of the method on the same plant: the reservation-based intersection manager of
Dresner & Stone (AIM: FCFS reservation of space-time tiles in the box) and its vehicles.

May import: agent, infrastructure, .plant, .baselines, .evaluation.
"""
