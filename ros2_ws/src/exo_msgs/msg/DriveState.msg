# Arming state of a drive-boundary node (every node that moves a motor: ankle_plant,
# canopen_drive, arm_plant, knee_ankle_leg, hip_leg). Published with transient-local durability on
# every change and periodically (node clock). The motor moves only in STATE_ARMED; any stop latches
# STATE_STOPPED, and only an explicit reset (-> STATE_DISARMED) plus arm moves the motor again.
std_msgs/Header header
string node_name
uint8 state                            # STATE_*
bool armed                             # state == STATE_ARMED
uint32 stop_flags                      # FaultStatus.FAULT_* bits that caused the latched stop
string reason                          # why the drive stopped (or was refused), human readable
uint64 accepted_commands               # commands used
uint64 rejected_commands               # commands refused (non-finite, beyond limits, implausible tick)
uint64 stale_trips                     # loss of the command stream (wall time)
uint64 implausible_measurements        # samples outside the physical ranges
float64 command_timeout_s              # freshness limit in force (launch-time safety file)
float64[] command_limits               # |command| limit per channel in force (safety file)
uint8 STATE_DISARMED = 0
uint8 STATE_ARMED = 1
uint8 STATE_STOPPED = 2
