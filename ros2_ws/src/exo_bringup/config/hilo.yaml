# Human-in-the-loop optimization (thesis ch. 7.2) on top of an ankle graph: the simulated
# respirometer (on a lab PC, a respirometer reader instead), the breath-by-breath metabolic
# estimator and the optimizer that sets the spline generator of torque_profile. An rcl parameter
# file; hilo_sim.launch.py / hilo_drive.launch.py pass it after the ankle file.
respirometer_sim:
  ros__parameters:
    seed: 1
    n_strides: 4
    stride_source: sensors

metabolic_estimator:
  ros__parameters:
    body_mass_kg: 55.0

hilo_optimizer:
  ros__parameters:
    algorithm: cmaes
    seed: 1
    evaluations: 32                  # ch. 7.2.6
    evaluation_s: 120.0              # 2 min per condition (ch. 7.2.6)
    target_node: torque_profile
    estimator_node: metabolic_estimator
