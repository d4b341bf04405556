# Knee-ankle exoskeleton sensor sample (energy shaping, seed 001_1c565f5493c83223), one per tick.
# Ankle in the AnkleSensors convention (plantarflexion positive, zero where the shank is
# perpendicular to the foot); knee and heel angle in the seed's convention.
std_msgs/Header header
uint64 tick                      # control tick index k
float64 ankle_angle_rad          # plantarflexion positive (seed 001 theta_a = -ankle_angle_rad)
float64 ankle_velocity_rad_s
float64 knee_angle_rad           # theta_k: 0 with the leg straight, flexion negative
float64 knee_velocity_rad_s
float64 heel_angle_rad           # phi: heel-to-ankle line against the vertical (foot IMU)
float64 heel_velocity_rad_s
float64 ankle_torque_nm          # measured exoskeleton ankle torque, plantarflexion positive
float64 knee_torque_nm           # measured exoskeleton knee torque, extension positive
bool heel_contact                # heel switch closed (stance)
uint32 fault_flags               # FaultStatus.FAULT_* bits raised by the plant or driver
