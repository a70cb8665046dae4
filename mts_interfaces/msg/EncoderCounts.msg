# Raw quadrature-encoder counter registers at the simulation/hardware boundary.
std_msgs/Header header         # stamp: instant the counters were latched
string[] name                  # shaft names, e.g. driving, driven
uint32[] count                 # counts (x4 quadrature edges), wraps modulo 2^32
