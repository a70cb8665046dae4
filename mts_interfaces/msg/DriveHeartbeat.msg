# The stepper driver's sign of life, for the power-stage supervisor (power_stage node).
# Published on the steady wall clock in every lifecycle state; its silence, or the death of
# the process it names, makes the supervisor switch the power stage off.
std_msgs/Header header   # stamp: wall clock when sent
uint32 pid               # the driver's process (the container's, when composed)
uint64 start_time        # that process's start time, clock ticks since boot (/proc/<pid>/stat field 22)
string boot_id           # /proc/sys/kernel/random/boot_id of the driver's machine
string stage             # lifecycle state: unconfigured, inactive, active, shutdown, ...
bool enabled             # the drive output is enabled (coils energised)
float64 step_rate        # microsteps/s of the output, signed
