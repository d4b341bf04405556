# The hip configuration (seed 003): the simulated 2-link swing leg and torque_profile running the
# admittance shaping generator (Z_f of eqs. 41/50), in real time. An rcl parameter file.
hip_leg:
  ros__parameters:
    seed: 1

torque_profile:
  ros__parameters:
    generator: admittance
