"""Network design (paper Sections II.B and III): the grid road network, servicing and continuity
offsets, constraint residuals, the MILP offset/wavelength design, operating points, conflict slots.

The vehicle recomputes the design from the travelling scenario (content-hashed), so it lives on
board. May import: agent.coordination, agent.scenario, agent.tracker, agent.jit, agent.arrays.
"""
