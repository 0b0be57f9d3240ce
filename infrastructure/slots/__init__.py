"""Wave slots as a resource: the slot scheduler a roadside slot manager runs (slots a half wave
apart on the Kuramoto clock at every box, granted as continuous sequences along a route, with
conflicting pairs at least the design gap apart and followers at a safe headway).

May import: agent.
"""
