description: >
  The sweep runner's overhead benchmark (python -m rope_sim.bench sweep): 1000 runs of the
  hanging spring rope of scenarios/hang_still.yaml over avatar mass x stiffness x damping.
scenario: hang_still
grid:
  avatar.mass: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 15.0, 20.0]
  rope.stiffness: [5e3, 1e4, 2e4, 3e4, 5e4, 1e5, 2e5, 5e5, 1e6, 2e6]
  rope.damping: [0.0, 20.0, 50.0, 100.0, 150.0, 200.0, 300.0, 500.0, 1000.0, 2000.0]
time_limit: 300
