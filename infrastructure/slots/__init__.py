"""Wave slots as a resource: the slot scheduler a roadside slot manager runs (slots a half wave
apart on the Kuramoto clock at every box, granted as continuous sequences along a route, with
conflicting pairs at least the design gap apart and followers at a safe headway).

Modules: ``wave_slots`` (the scheduler), ``manager_core`` (a manager's message handling, pure),
``manager_config`` and ``manager_node`` (``kv2x slots``, the Zenoh adapter) and
``route_reservation`` (an agent's reservation of a route across several managers, pure).

May import: agent.
"""
