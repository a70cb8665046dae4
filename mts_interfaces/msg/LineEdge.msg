# One transition seen by a line sensor (0.2 mm laser spot over 0.3 mm printed lines).
builtin_interfaces/Time stamp  # s, instant of the transition (kernel timestamp on the rig)
uint8 sensor                   # 1, sensor index: 0 = first along the width, 1 = second
bool rising                    # true: spot enters a dark line; false: spot leaves it
