# Hip exoskeleton sensor sample (admittance shaping, seed 003_b0ccbcf208e4ec5c), one per tick.
std_msgs/Header header
uint64 tick                      # control tick index k
float64 hip_angle_rad            # theta_1: thigh from the downward vertical, flexion positive
float64 hip_velocity_rad_s       # Omega_h = Omega_e (rigid coupling, seed 003 section III-B)
float64 hip_torque_nm            # measured exoskeleton hip torque, flexion positive
uint32 fault_flags               # FaultStatus.FAULT_* bits raised by the plant or driver
