# What the stepper drive is told to do: the pulse train at the device boundary.
std_msgs/Header header               # stamp: instant this output takes effect
builtin_interfaces/Time command_stamp  # s, stamp of the speed command this output carries (lockstep: the sample it answers)
float64 step_rate                    # microsteps/s, signed: positive = feeding direction
uint16 microsteps                    # 1, microsteps per full step
bool enabled                         # false: driver output disabled (coils off, no pulses)
