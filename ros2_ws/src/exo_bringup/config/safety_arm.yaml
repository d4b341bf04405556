# Launch-time hard limits of the rehabilitation arm (arm_plant). Read-only parameters of the
# node; the values equal exo_safety.limits.ARM_DEFAULTS (tested in
# exo_safety/test/test_limits.py).
/**:
  ros__parameters:
    safety:
      # joint torque command limit, N m: twice arm_plant's simulated actuator saturation
      # (torque_limit_nm 500); a command beyond is refused (zero torque)
      max_joint_torque_nm: 1000.0
      # no accepted command for 50 ms of wall time (25 periods at 500 Hz): protective stop
      command_timeout_s: 0.05
      # a command must answer one of the last 10 states the plant published
      max_command_lag_ticks: 10
      # joint angle range: a generous bound (over 1.5 turns either way; the ch. 3.5 starts are
      # within +-2.7 rad), beyond which the encoder reading cannot be real
      joint_angle_range_rad: [-10.0, 10.0]
      # joint velocity range: a generous physical bound, not derived from a measurement
      joint_velocity_range_rad_s: [-50.0, 50.0]
      # human force sensor reading (task space), N: a generous physical bound
      force_range_n: [-2000.0, 2000.0]
