"""The onboard agent process (``kv2x agent``): one vehicle's control step over received messages
(``agent.onboard.control``, no zenoh) and its Zenoh node (``agent.onboard.node``).

May import: agent.
"""
