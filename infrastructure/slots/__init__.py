"""Wave slots as a resource: the slot scheduler a roadside slot manager runs (slots a half wave
apart on the Kuramoto clock at every box, granted as continuous sequences along a route, with
conflicting pairs at least the design gap apart and followers at a safe headway).

Modules: ``wave_slots`` (the scheduler), ``manager_core`` (a manager's message handling, pure),
``manager_config`` and ``manager_node`` (``kv2x slots``, the Zenoh adapter) and
``route_reservation`` (an agent's reservation of a route across several managers, pure). The
half-wave slot scheduler of ``kuramoto-slots`` (``agent.safety.wave_slot_reservation``) as a
roadside process: ``wave_assembly`` (built from a scenario; its re-grant), ``wave_desk`` (its
wire side and the plant's lockstep questions, pure), ``wave_config`` and ``wave_node`` (``python
-m infrastructure.slots.wave_node``, the Zenoh adapter).

May import: agent.
"""
