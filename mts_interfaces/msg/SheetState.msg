# Estimated state of the sheet, from the line sensors (line_velocity_estimator).
# Published at every accepted edge and at a fixed rate in between (extrapolated = true).
std_msgs/Header header        # stamp: the instant the estimate refers to
float64 position              # m, distance the sheet has travelled past sensor 0 (look-up-table corrected)
float64 velocity              # m/s, sheet speed along the feed direction (positive = feeding)
float64 acceleration          # m/s^2, along the feed direction
float64 skew                  # rad, sheet yaw: atan(position difference of the two sensors / sensor spacing)
bool sheet_present            # true while lines are being read under the sensors
float32 quality               # 1 (0..1): 0 = no information, 1 = fresh, consistent edges
bool extrapolated             # true when predicted between edges, false at an edge
int32 line_index              # index of the last line crossed by sensor 0 (-1 = none yet)
uint32 edges_accepted         # 1, count since the sheet arrived
uint32 edges_rejected         # 1, spurious, bouncing or invalid edges dropped since start
