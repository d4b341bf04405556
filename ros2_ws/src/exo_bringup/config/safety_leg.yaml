# Launch-time hard limits of the knee-ankle and hip legs (knee_ankle_leg, hip_leg). Read-only
# parameters of the nodes; the values equal exo_safety.limits.LEG_DEFAULTS (tested in
# exo_safety/test/test_limits.py).
/**:
  ros__parameters:
    safety:
      # joint torque setpoint limit, N m: a generous bound above the energy-shaping and
      # admittance setpoints; a setpoint beyond is refused (zero torque)
      max_joint_torque_nm: 200.0
      # no accepted setpoint for 20 ms of wall time (10 periods at 500 Hz): protective stop
      command_timeout_s: 0.02
      # a setpoint must answer one of the last 10 samples the leg published
      max_command_lag_ticks: 10
      # joint angle range: just over half a turn either way (+-3.2 rad > pi)
      joint_angle_range_rad: [-3.2, 3.2]
      # joint velocity range: a generous physical bound, not derived from a measurement
      joint_velocity_range_rad_s: [-50.0, 50.0]
