# Launch-time hard limits of the ankle exoskeleton (ankle_plant, canopen_drive, torque_loop,
# torque_profile). Every node declares these as read-only parameters: nothing can raise them at
# run time. The values equal exo_safety.limits.ANKLE_DEFAULTS (tested in
# exo_safety/test/test_limits.py); where each comes from is said next to it and in the docstring
# of exo_safety/limits.py.
/**:
  ros__parameters:
    safety:
      # the motor velocity command limit the loop always had (the drive's own limit is 400,
      # thesis ch. 4.2.3); the drive refuses a command beyond it
      max_motor_velocity_rad_s: 300.0
      # no accepted command for 20 ms of wall time (10 periods at 500 Hz) = a dead or starved
      # loop: protective stop (real-time p99 round trip 1.4-4.4 ms on a loaded 2-core PC)
      command_timeout_s: 0.02
      # a command must answer one of the last 10 samples the drive published
      max_command_lag_ticks: 10
      # torque_profile's cap of the desired torque (the thesis' largest desired peak is
      # 45-50 N m, Table 4.1); torque_loop clamps the desired torque to it
      max_desired_torque_nm: 60.0
      # torque_loop's measured-torque limit: above it the loop unloads the cable
      max_torque_nm: 80.0
      # above this measured torque the drive lets commands only unload the cable
      drive_torque_limit_nm: 100.0
      # upper bound of torque_loop's setpoint_timeout_ticks / sensor_timeout_ticks
      max_timeout_ticks: 10
      # a sensor tick jump larger than this (or any step back) is a driver restart for
      # torque_loop: FAULT_SENSOR_TICK_JUMP, zero commands until /exo/low_level/reset
      max_sensor_tick_jump: 50
      # physical ranges, a factor 2-4 beyond what walking on the simulated plant reaches
      # (torque -0.6..56 N m): outside them the sensor or the mechanics is broken
      torque_range_nm: [-60.0, 250.0]
      # walking reaches -0.25..0.5 rad
      ankle_angle_range_rad: [-1.2, 1.2]
      # walking reaches 7.6 rad/s
      ankle_velocity_range_rad_s: [-30.0, 30.0]
      # the pulley angle sensor's plausible range
      pulley_angle_range_rad: [-50.0, 50.0]
      # beyond these pulley angles the drive lets commands only move the pulley back
      pulley_angle_limits_rad: [-20.0, 20.0]
      # pulley velocity = motor velocity / gear ratio 5: the motor range divided by 7.5
      pulley_velocity_range_rad_s: [-200.0, 200.0]
      # walking reaches 264 rad/s (all four high-level controllers); the drive's limit is 400
      motor_velocity_range_rad_s: [-1500.0, 1500.0]
