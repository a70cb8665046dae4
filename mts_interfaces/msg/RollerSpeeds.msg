# Surface speeds of the two roller shafts (encoder_reader).
std_msgs/Header header         # stamp: instant the counters were latched
float64 driving                # m/s, driving-roller surface speed R1 * omega1 (positive = feeding)
float64 driven                 # m/s, driven-roller surface speed R2 * omega2 (positive = feeding)
float64 driving_angle          # rad, driving shaft's unwrapped angle at the latch (the run-out feed-forward's index)
float64 driven_angle           # rad, driven shaft's (the fused estimator's fast channel)
