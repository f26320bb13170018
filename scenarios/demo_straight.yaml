description: >
  Demo 3 of 3, straight rope (Umihara Kawase style): walk right, jump, fire straight up at the top
  of the jump to catch the ceiling overhang, pump the swing right and left; on the way back the
  rope meets the small peg block and bends around three of its corners ('wrap' events) while
  the avatar is reeled in and touches down on the peg, then straightens again past them
  ('unwrap'); pump right and release, flying over the wall block to land on the far side. The straight rope is a straight line between anchor, corners and avatar.
level: default.tmx
duration: 11
sample_rate: 20
params:
  rope.type: straight
inputs:
  - {t: 0.0, move: [1, 0]}
  - {t: 0.6, move: [1, 0], jump: true}
  - {t: 0.7, move: [1, 0]}
  - {t: 1.3, move: [0, 1], fire: true}
  - {t: 1.35, move: [1, 0]}
  - {t: 2.0, move: [-1, 0]}
  - {t: 3.6, move: [0, -1]}
  - {t: 4.6, move: [1, 0]}
  - {t: 5.6, move: [-1, 0]}
  - {t: 6.6, move: [1, 0]}
  - {t: 7.4, move: [1, 0], release: true}
  - {t: 9.0, move: [0, 0]}
