"""The bundled grid plant (triple integrators on their routes), its compiled kernels, its
numpy reference and the demand.

May import: agent.
"""
