description: >
  Demo 1 of 3, spring rope (the prototype's default): walk right, jump, fire straight up at the
  top of the jump so the rope catches the ceiling overhang, swing right and back, pump a swing to
  the left, reel in (down arrow), swing right hard and release at the top of the swing, land on
  the wall block, then walk off it. Spring ropes are point masses joined by stiff springs.
level: default.tmx
duration: 11
sample_rate: 20
params:
  rope.type: spring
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
  - {t: 7.15, move: [0, 0], release: true}
  - {t: 9.0, move: [-1, 0]}
  - {t: 10.0, move: [0, 0]}
