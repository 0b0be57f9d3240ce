"""Signal Phase and Timing from the Kuramoto mean phase: windows, messages, the conflict check,
the broadcaster's plan and state, its audit, the offline export and the ``kv2x spat`` process;
and, for ``kuramoto-slots``, the SPaT that follows the slot grants (``grant_windows``,
``grant_commit``, ``grant_build``, ``slot_grants``: a movement green only around the box
instants granted to it).

May import: agent.
"""
