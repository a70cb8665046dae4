# Internal state of fuzzy_controller at one control step.
std_msgs/Header header         # stamp: the sample instant this step answers
string controller              # fuzzy2 | fuzzy4 | pi | open_loop
float64 target_speed           # m/s, target sheet speed
float64 feedforward            # m/s, feedforward roller speed (= target)
float64 trim                   # m/s, controller correction added to the feedforward
float64 command                # m/s, roller speed commanded after saturation and rate limit
float64 error                  # m/s, target_speed - sheet velocity
float64 sheet_acceleration     # m/s^2, input used
string[] input_names           # names of the controller inputs, in order
float64[] inputs               # the inputs, in their own SI units, in the order of input_names
bool stale_input               # true: sheet/state too old or sheet absent; feedforward held
bool saturated                 # true: command clipped by the speed limits
bool rate_limited              # true: command clipped by the rate limit
bool no_rule_fired             # true: fuzzy inference fired no rule; trim held at its default
