# Desired exoskeleton torque from a high-level generator, one per sensor sample.
std_msgs/Header header
uint64 tick                       # tick of the sensor sample it answers
float64 desired_torque_nm         # desired plantarflexion torque, >= 0, capped by the safety limit
bool stance                       # true in stance (torque tracking), false in swing (slack tracking)
uint32 stride_index               # strides counted from the first detected heel strike
uint32 sample_index               # samples since the last heel strike (iterative learning index)
float64 time_since_heel_strike_s
float64 stride_period_estimate_s  # running estimate used by time-based profiles
string generator                  # time, angle, nmm, emg, linear, piecewise, spline, zero,
                                  # energy_shaping, admittance
uint32 flags                      # FLAG_* bits below
# Signed joint torques of the knee-ankle (energy_shaping) and hip (admittance) configurations,
# capped symmetrically at the safety limit. With the ankle-only generators the signed ankle torque
# equals desired_torque_nm and the knee and hip torques are zero.
float64 desired_ankle_torque_signed_nm  # plantarflexion positive, may be negative (bidirectional
                                        # actuator); desired_torque_nm = max(0, this) (cable)
float64 desired_knee_torque_nm    # knee extension positive (seed 001)
float64 desired_hip_torque_nm     # hip flexion positive (seed 003)
uint32 FLAG_CAPPED = 1            # the generator asked for more than the cap
uint32 FLAG_INPUT_REJECTED = 2    # a non-finite input was rejected; zero torque was output
uint32 FLAG_EMG_SATURATED = 4
uint32 FLAG_STRIDE_DISCARDED = 8  # missed or double heel strike: this stride is not learned from
