rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    config: '{"ankle_plant": {"delay_s": 0.006, "model": "full", "spring": "ch4",
      "transmission_ratio": 2.9}, "graph": {"executor": "events", "mode": "lockstep",
      "rate_hz": 500.0, "seed": 1, "strides": 30}, "recorder": {}, "torque_loop":
      {"controller": "pd", "pd.kd_s": 0.01, "pd.kp_rad_per_nm": 0.093, "t_s": 0.25},
      "torque_profile": {"generator": "time", "max_torque_nm": 60.0, "time.peak_torque_nm":
      45.0, "time.stride_period_s": 1.1}}'
    created_utc: '2026-12-18T14:25:13.375430+00:00'
    git_revision: 1840cb0-dirty
    seed: '1'
    strides: '2'
  duration:
    nanoseconds: 1797603915038000000
  files:
  - duration:
      nanoseconds: 1797603915038000000
    message_count: 4094
    path: bag.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 4094
  relative_file_paths:
  - bag.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1020
    topic_metadata:
      name: /exo/sensors
      offered_qos_profiles: []
      serialization_format: cdr
      type: exo_msgs/msg/AnkleSensors
      type_description_hash: 
        RIHS01_cf3434a05a04f9c302c51829e574755b97445da17ccb4b61a0423707a0fe2ffe
  - message_count: 1020
    topic_metadata:
      name: /exo/ground_truth
      offered_qos_profiles: []
      serialization_format: cdr
      type: exo_msgs/msg/PlantGroundTruth
      type_description_hash: 
        RIHS01_7760ad92e429b6d94b1a865c174d45ea42cc1a6e02d112950378125e9bb34248
  - message_count: 1020
    topic_metadata:
      name: /exo/torque_setpoint
      offered_qos_profiles: []
      serialization_format: cdr
      type: exo_msgs/msg/TorqueSetpoint
      type_description_hash: 
        RIHS01_97b3eba2247e387b6b5bbe9ba07ca606ef8f0365b3dd6ef1b8a74eed80e7b1d9
  - message_count: 1020
    topic_metadata:
      name: /exo/motor_command
      offered_qos_profiles: []
      serialization_format: cdr
      type: exo_msgs/msg/MotorCommand
      type_description_hash: 
        RIHS01_9543a4b10abbccdfaec295b727e537815d1ee13715221d4d2a999dc33d72e76f
  - message_count: 3
    topic_metadata:
      name: /exo/gait_phase
      offered_qos_profiles: []
      serialization_format: cdr
      type: exo_msgs/msg/GaitPhase
      type_description_hash: 
        RIHS01_d43847f44e4df80755b24c5ad6cc132cad125e81b91c622ef2c3bbc5f8fa454c
  - message_count: 2
    topic_metadata:
      name: /exo/stride_summary
      offered_qos_profiles: []
      serialization_format: cdr
      type: exo_msgs/msg/StrideSummary
      type_description_hash: 
        RIHS01_76b3dbe8373ac1b42a83a7cf7f4ca7246a4bf822fad4a6d61f8524ba6bf1b634
  - message_count: 2
    topic_metadata:
      name: /exo/plant/faults
      offered_qos_profiles: []
      serialization_format: cdr
      type: exo_msgs/msg/FaultStatus
      type_description_hash: 
        RIHS01_4dae2b537f08c5ad055aeca0b48341895db3b1373f7cb8693b860e6f90f41603
  - message_count: 0
    topic_metadata:
      name: /exo/high_level/faults
      offered_qos_profiles: []
      serialization_format: cdr
      type: exo_msgs/msg/FaultStatus
      type_description_hash: 
        RIHS01_4dae2b537f08c5ad055aeca0b48341895db3b1373f7cb8693b860e6f90f41603
  - message_count: 3
    topic_metadata:
      name: /exo/low_level/faults
      offered_qos_profiles: []
      serialization_format: cdr
      type: exo_msgs/msg/FaultStatus
      type_description_hash: 
        RIHS01_4dae2b537f08c5ad055aeca0b48341895db3b1373f7cb8693b860e6f90f41603
  - message_count: 4
    topic_metadata:
      name: /exo/drive/state
      offered_qos_profiles: []
      serialization_format: cdr
      type: exo_msgs/msg/DriveState
      type_description_hash: 
        RIHS01_1e5f0f2886c88ce15c02a1729cccd4ad00a7af07431d953ac2caeb110ed9371f
  version: 9
