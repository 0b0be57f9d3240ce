"""Everything a vehicle runs: the method's maths, its messages and its Zenoh runtime.

What an onboard install needs and nothing more. Subpackages, lowest first: ``jit`` (the optional
compiled-kernel decorator), ``tracker``, ``coordination``, ``wire``, ``scenario``, ``design``,
``runtime``, ``controller``, ``safety``, ``onboard`` (the agent process).

May import: numpy, scipy, pydantic, osqp, daqp, numba (lazily), zenoh (only in ``agent.runtime``
and ``agent.onboard``); never ``infrastructure``, ``simulator_bridge`` or ``kv2x``.
"""
