"""Eclipse SUMO: export, import, plants behind the plant protocol, mixed traffic, SSM and HBEFA
checks. TraCI, libsumo and sumolib appear only here.

May import: agent, infrastructure, .plant, .baselines, .evaluation, .competitors, .runs.
"""
