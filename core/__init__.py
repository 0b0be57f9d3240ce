"""Pure shared core: phase maths, topology, dynamics, tracker, controller, scenario, network,
design and SPaT logic (numpy/scipy/osqp/pydantic only; no I/O)."""
