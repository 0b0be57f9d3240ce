"""The minimum-jerk arrival tracker (paper section "Optimal mean-phase tracking"): analytic
quintic, condensed QP (DAQP), OSQP, explicit fallback law, vehicle dynamics, settings.

May import: agent.jit, agent.arrays.
"""
