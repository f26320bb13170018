# rope_sim parameters, the defaults of every row of rope_sim/core/params.py.
# Generated: python -m rope_sim.adapters.ros.params_bridge --write config/rope_sim.yaml
# (a test checks this file against the table). Use with:
#   sim --ros-args --params-file config/rope_sim.yaml
# Each value is commented with its unit, its range and when a change applies.
world:
  ros__parameters:
    gravity: 9.81  # m/s², 0 … 100; live
    avatar:
      mass: 5.0  # kg, 0.01 … 1000; live
      move_speed: 5.0  # m/s, 0 … 50; live
      jump_speed: 7.0  # m/s, 0 … 50; live
      air_accel: 12.0  # m/s², 0 … 200; live
      size: 0.6  # m, 0.1 … 4; on reset
    physics:
      rate: 60  # Hz, 10 … 1000; live
      substeps: 2  # 1 … 64; live
      iterations: 30  # 1 … 100; live
    level: 'default.tmx'  # any; set: reloads the level
    sim:
      real_time_factor: 1.0  # 0.01 … 100; live
      unpaced: false  # true | false; live
    input:
      timeout: 0.5  # s, 0.01 … 10; live
    joy:
      axis_x: 0  # index, 0 … 31; live
      axis_y: 1  # index, 0 … 31; live
      scale_x: -1.0  # -10 … 10; live
      scale_y: 1.0  # -10 … 10; live
      button_jump: 0  # index, 0 … 31; live
      button_fire: 1  # index, 0 … 31; live
      button_release: 2  # index, 0 … 31; live
    record:
      path: ''  # any; at start
      live: ''  # any; at start
rope:
  ros__parameters:
    rope:
      type: 'spring'  # spring | rigid | straight; next rope
      spring_method: 'xpbd'  # xpbd | explicit; next rope
      segment_length: 0.25  # m, 0.05 … 2; next rope
      min_length: 1.0  # m, 0.1 … 100; live
      max_length: 12.0  # m, 0.1 … 100; live
      mass: 0.05  # kg, 0.001 … 100; next rope
      stiffness: 20000.0  # N, 100 … 1e+08; live
      damping: 200.0  # N·s, 0 … 1e+06; live
      reel_speed: 2.0  # m/s, 0 … 20; live
      break_tension: 0.0  # N, 0 … 1e+07; live
teleop_keyboard:
  ros__parameters:
    rate: 20.0  # Hz, 1 … 100; live
    key_timeout: 0.6  # s, 0.05 … 5; live
