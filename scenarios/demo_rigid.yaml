description: >
  Demo 2 of 3, rigid rope: walk right, jump, fire straight up at the
  top of the jump so the rope catches the ceiling overhang, swing right and back, pump a swing to
  the left, reel in (down arrow), swing right hard and release at the top of the swing and land
  beside the wall block. Rigid ropes are a chain of balls held at fixed distances: they never
  stretch, so the swing is a little livelier than the spring rope's.
level: default.tmx
duration: 11
sample_rate: 20
params:
  rope.type: rigid
inputs:
  - {t: 0.0, move: [1, 0]}
  - {t: 0.6, move: [1, 0], jump: true}
  - {t: 0.7, move: [1, 0]}
  - {t: 1.3, move: [0, 1], fire: true}
  - {t: 1.35, move: [0, 0]}
  - {t: 3.2, move: [-1, 0]}
  - {t: 4.0, move: [0, 0]}
  - {t: 4.8, move: [0, -1]}
  - {t: 6.0, move: [1, 0]}
  - {t: 6.8, move: [0, 0]}
  - {t: 6.9, move: [0, 0], release: true}
  - {t: 9.0, move: [-1, 0]}
  - {t: 10.0, move: [0, 0]}
