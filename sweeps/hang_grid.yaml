description: >
  The hanging spring rope of scenarios/hang_still.yaml over avatar mass x rope stiffness, at two
  solver settings (rate and substeps zipped: 60 Hz x 2 and 120 Hz x 1 take the same substep).
scenario: hang_still        # a name in scenarios/, or a path relative to this file
duration: 2.0               # overrides the scenario's 4 s
set:                        # fixed for every run
  rope.type: spring
grid:                       # Cartesian product: 3 x 3 = 9 ...
  avatar.mass: [2.0, 5.0, 20.0]
  rope.stiffness: [1e3, 2e4, 1e6]
zip:                        # ... x 2 (varied together) = 18 runs
  physics.rate: [60, 120]
  physics.substeps: [2, 1]
repeats: 1
time_limit: 120             # wall seconds per run
