description: >
  The avatar starts in mid-air below the ceiling overhang with a spring rope already attached
  (rope_at_start) and settles into hanging straight down. The browser test renders this one:
  the rope is vertical and the avatar hangs below the anchor.
level: default.tmx
duration: 4
sample_rate: 20
avatar_start: [16.0, 6.0]
rope_at_start: {anchor: [16.0, 15.04]}
