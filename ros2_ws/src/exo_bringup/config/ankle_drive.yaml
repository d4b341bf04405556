# The ankle graph on the real drive: canopen_drive (CiA 402 drive + CANopen I/O node) + H1 time
# profile + PD*, in real time. An rcl parameter file (one --params-file for every node);
# ankle_drive.launch.py sets interface, channel, simulate and rate from its arguments.
canopen_drive:
  ros__parameters:
    interface: socketcan             # python-can interface of the lab PC
    channel: can0
    bitrate: 1000000
    drive_node_id: 1
    io_node_id: 2
    gear_ratio: 5.0                  # motor-to-pulley (ch. 4.2.1)

torque_profile:
  ros__parameters:
    generator: time
    max_torque_nm: 60.0
    time:
      stride_period_s: 1.1           # xi (eq. 4.28)
      peak_torque_nm: 45.0           # tau_p (eq. 4.28)

torque_loop:
  ros__parameters:
    controller: pd
    t_s: 0.25                        # T (eq. 4.12, Table 4.4)
    pd:
      kp_rad_per_nm: 0.093           # K_p (Table 4.4)
      kd_s: 0.010                    # K_d (Table 4.4)
