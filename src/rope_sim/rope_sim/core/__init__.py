"""The simulation core: plain Python (pymunk + numpy), no ROS and no Rerun.

Modules, one concept each:
  params  - the parameter table (single source of truth)
  level   - Tiled maps -> merged static blocks, spawn, objects
  avatar  - the player's box and its controls
  ropes/  - the rope models behind one interface (base.Rope)
  world   - the World: stepping stages, firing, events, samples
  scenario - the scenario file format (load + validate)
"""
