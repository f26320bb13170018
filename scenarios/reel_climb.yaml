description: >
  Reeling: a rigid rope from the spawn point up to the left platform's underside; holding down
  shortens the rope at rope.reel_speed and lifts the avatar off the floor until rope.min_length,
  holding up lets it back down. Halfway the reel speed is doubled with a live parameter change.
level: default.tmx
duration: 8
sample_rate: 20
params:
  rope.type: rigid
inputs:
  - {t: 0.2, move: [0, 1], fire: true}
  - {t: 0.3, move: [0, -1]}
  - {t: 3.0, move: [0, 0], set: {rope.reel_speed: 4.0}}
  - {t: 3.5, move: [0, 1]}
  - {t: 5.0, move: [0, -1]}
  - {t: 6.5, move: [0, 0]}
