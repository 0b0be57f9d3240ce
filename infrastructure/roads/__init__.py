"""General road networks (imported from SUMO): the road graph, its offset and wavelength
design, and the yield rule of fallback movements.

May import: agent.
"""
