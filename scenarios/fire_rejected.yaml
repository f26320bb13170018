description: >
  Firing rules: from the spawn point, a fire to the right finds the wall block 13.8 m away, beyond
  rope.max_length (12 m), and is rejected; a fire straight up attaches to the underside of the
  left platform; after releasing, walking up to the wall block and firing at it from half a metre
  is rejected as nearer than rope.min_length (1 m). Watch /events for the reasons.
level: default.tmx
duration: 6
sample_rate: 20
inputs:
  - {t: 0.2, move: [0, 0], fire: true}
  - {t: 0.8, move: [0, 1], fire: true}
  - {t: 0.85, move: [0, 0]}
  - {t: 1.8, release: true}
  - {t: 2.0, move: [1, 0]}
  - {t: 5.2, move: [1, 0], fire: true}
  - {t: 5.3, move: [0, 0]}
