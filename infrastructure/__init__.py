"""Everything the roadside runs: SPaT, road-network design for imported networks, the router and
aggregator, PKI and ACL. Imports ``agent`` for the messages and the maths.

Subpackages: ``roads``, ``security``, ``spat``, then ``roadside``. May import: agent; never
``simulator_bridge`` or ``kv2x``.
"""
