# Fault and diagnostic status of a node; published on change and periodically.
std_msgs/Header header
string node_name
uint32 fault_flags                # active FAULT_* bits
uint32 latched_flags              # bits that stay until an explicit reset
bool estop                        # latched e-stop engaged
uint64 nonfinite_rejected_count   # messages with NaN/inf rejected
uint64 stale_count                # watchdog trips
uint64 out_of_range_count         # inputs outside their limits
string message                    # last fault, human readable
uint32 FAULT_NONE = 0
uint32 FAULT_NONFINITE_INPUT = 1
uint32 FAULT_STALE_SENSORS = 2
uint32 FAULT_STALE_SETPOINT = 4
uint32 FAULT_STALE_COMMAND = 8
uint32 FAULT_TORQUE_LIMIT = 16
uint32 FAULT_VELOCITY_LIMIT = 32
uint32 FAULT_ESTOP = 64
uint32 FAULT_DRIVE = 128
uint32 FAULT_BUS_SILENT = 256
uint32 FAULT_LEARNING_DIVERGED = 512
uint32 FAULT_OUT_OF_RANGE_COMMAND = 1024
uint32 FAULT_LOCKSTEP_TIMEOUT = 2048
uint32 FAULT_SENSOR = 4096
uint32 FAULT_TICK_IMPLAUSIBLE = 8192          # a command tick that no sample of this node asked for
uint32 FAULT_IMPLAUSIBLE_MEASUREMENT = 16384  # a measurement outside its physical range
uint32 FAULT_SENSOR_TICK_JUMP = 32768         # sensor ticks jumped or restarted (driver restart)
uint32 FAULT_DISARMED = 65536                 # the drive is not armed: motor held at zero
uint32 FAULT_DISCONTINUITY = 131072           # a data stream restarted its clock, jumped or left a gap
