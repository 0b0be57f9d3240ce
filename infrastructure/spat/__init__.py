"""Signal Phase and Timing from the Kuramoto mean phase: windows, messages, the conflict check,
the broadcaster's plan and state, its audit, the offline export and the ``kv2x spat`` process.

May import: agent.
"""
