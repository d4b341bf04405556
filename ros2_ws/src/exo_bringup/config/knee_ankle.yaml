# The knee-ankle configuration (seed 001): the simulated stance leg and torque_profile running the
# energy shaping generator (eq. 4), in real time. An rcl parameter file.
knee_ankle_leg:
  ros__parameters:
    seed: 1

torque_profile:
  ros__parameters:
    generator: energy_shaping
