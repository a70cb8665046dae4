# Ground truth from the simulated plant (sim_plant only; never available on the rig).
std_msgs/Header header         # stamp: simulation time
uint32 sheet_id                # 1, increments at every feed_sheet
bool sheet_in_nip              # true while any part of the sheet is between the rollers
float64 sheet_position         # m, leading edge past the nip line (negative = not arrived)
float64 sheet_velocity         # m/s, along the feed direction
float64 sheet_acceleration     # m/s^2
float64 driving_roller_speed   # m/s, R1 * omega1
float64 driven_roller_speed    # m/s, R2 * omega2 (positive when carried along with the sheet)
float64 slip                   # m/s, driving_roller_speed - sheet_velocity
float64 slip_percent           # %, 100 * slip / driving_roller_speed (0 when still)
float64 normal_force           # N, total nip normal force (all three roller pairs)
float64 friction_driving       # N, F_k1: driving rollers on the sheet
float64 friction_driven        # N, F_k2: driven rollers on the sheet
float64 friction_guide         # N, F_k3: guide on the sheet
float64 motor_torque           # N m, electromagnetic torque on the rotor
float64 load_angle             # rad, electrical lag of the rotor behind the commanded field
uint64 lost_steps              # 1, full steps lost (stall) since start
