# Slip between the driving roller surface and the sheet (slip_monitor).
std_msgs/Header header         # stamp: the instant the inputs refer to
float64 roller_speed           # m/s, driving-roller surface speed (encoder)
float64 sheet_speed            # m/s, sheet speed (line sensors)
float64 slip                   # m/s, roller_speed - sheet_speed
float64 slip_percent           # %, 100 * slip / roller_speed (0 when the roller is still)
bool valid                     # false when the sheet is absent or an input is stale
