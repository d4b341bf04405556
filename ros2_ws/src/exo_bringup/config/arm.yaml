# The rehabilitation arm (thesis ch. 3): the simulated planar arm with a constant human force and
# the region-based adaptive passivity controller, in real time. An rcl parameter file.
arm_plant:
  ros__parameters:
    arm: planar
    human: constant
    human_force_n: [3.0, -2.0]       # task-space force of the simulated human, N
    seed: 1

arm_controller:
  ros__parameters:
    arm: planar
    trajectory: default
