"""Roadside processes: the Zenoh router and the per-intersection aggregator.

May import: agent, infrastructure.security.
"""
