# Roller surface speed set-point for the stepper driver.
std_msgs/Header header         # stamp: the sample instant this command answers
float64 speed                  # m/s, driving-roller surface speed (positive = feeding)
