# A segment of an identification protocol begins (mts identify record; docs/identification.md).
std_msgs/Header header        # stamp: the instant the segment begins, on the graph's clock
string kind                   # rollers | sheet | step | coast
uint32 index                  # 1, its place in the protocol (0 = first)
float64 normal_force          # N, total nip normal force the segment runs at (as set)
float64 force_read            # N, what the load cells read when it began (NaN: not read)
float64 speed                 # m/s, commanded roller surface speed (a step's new level, a coast's speed at the cut)
float64 speed_from            # m/s, a step's level before it (0 otherwise)
float64 seconds               # s, nominal length (on the rig a sheet segment lasts until the sheet has gone)
