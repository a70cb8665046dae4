# Simulated plant (mts_core.plant). SI units; keys ending in _mm are millimetres and are
# converted to metres once, at load. Sources: the seed paper (sections 2-3) where it gives a
# number, otherwise a stated assumption. docs/plant.md explains the model.
#
# Readings of the paper's numbers (DESIGN.md names the traps):
# * density: the paper's "8e-6 g/mm^3" is 100x too low for 80 g/m^2 paper 0.1 mm thick. The
#   plant uses density = grammage / thickness = 8e-4 g/mm^3 = 800 kg/m^3 (sheet mass 4.94 g).
# * EI: ei_model "plate" = E t^3 / 12 with E = 2250 MPa (the paper's "Young's modulus 2250",
#   read as MPa: a usual value for copy paper) times the full 210 mm width
#   = 3.94e-5 N m^2. Mass and stiffness of the 2-D model then share one width basis (sag and
#   frequencies depend only on EI / (mass per length)) and the nip forces are in newtons for
#   the whole sheet. The paper's eqs. (1)-(2) (Okuna) give 8.6e-5 / 7.3e-5 N m^2 per metre of
#   width: within 2.2x; select them with okuna_v / okuna_h.

# ideal: the clean physics the closed-form oracles test. testbed: the paper's rig as its
# authors met it (the section testbed below; docs/plant.md argues each default). The nodes'
# `profile` parameter and `--profile` on the experiment verbs set it.
profile: ideal

motor:
  full_steps_per_rev: 200        # 1.8 deg (paper, section 2.1)
  microsteps: 16
  holding_torque: 0.40           # N m, NEMA 17 class (assumption)
  pullout_corner: 1500.0         # full steps/s where pull-out torque falls to 1/sqrt(2) (assumption)
  rotor_inertia: 5.7e-6          # kg m^2 (NEMA 17 class)
  em_damping: 5.0e-3             # N m s/rad, damping of rotor speed vs field speed

rollers:
  radius_driving_mm: 10.0        # R1
  radius_driven_mm: 10.0         # R2
  roller_mass: 0.010             # kg, M1 = M2 per roller, I_G = M R^2 / 2 (eqs. 3, 5)
  n_pairs: 3                     # three roller pairs share the normal force (paper, 2.1)
  shaft_inertia: 2.5e-7          # kg m^2 per shaft
  bearing_torque_driving: 3.0e-5 # N m, Coulomb
  bearing_viscous_driving: 1.0e-5  # N m s/rad
  bearing_torque_driven: 3.0e-5  # N m, Coulomb: part of the load the nip must carry
  bearing_viscous_driven: 1.0e-5 # N m s/rad: the speed-dependent part of that load

contact:
  law: creep                     # creep | coulomb (the paper's sgn() law)
  normal_force: 0.7              # N, total over the three pairs
  mu_driving: 0.44               # mu1 (paper, 3.2)
  mu_driven: 0.44                # mu2
  mu_roller_roller: 0.8          # urethane on urethane, no sheet in the nip (assumption)
  creep_coefficient: 0.62        # N per unit slip ratio at normal_force_ref: calibrated so the
                                 # open-loop slip at 0.7 N, 60 mm/s is ~3 % (Fig. 9 shows a
                                 # clear speed difference); Hertz theory for stiff urethane
                                 # would give ~100x less
  normal_force_ref: 0.7          # N
  creep_exponent: 0.5            # C ~ N^0.5 (Hertz line contact width ~ sqrt(N))
  creep_speed_min: 1.0e-3        # m/s, rolling-speed floor of the slip ratio
  coulomb_velocity: 1.0e-3       # m/s, sgn() regularisation (steady slip < 1 mm/s x load / mu N)

sheet:
  model: rigid                   # rigid | flexible
  length_mm: 294.0               # along the feed (paper, 2.2)
  width_mm: 210.0
  thickness_mm: 0.1
  grammage: 0.080                # kg/m^2 (80 g/m^2); density = grammage / thickness
  youngs_modulus: 2.25e9         # Pa (paper: 2250, read as MPa)
  ei_model: plate                # plate | okuna_v | okuna_h (see the header)
  start_gap_mm: 2.0              # feed_sheet(): leading edge this far upstream of the nip

flexible:
  n_segments: 99                 # paper, 3.2
  segment_length_mm: 3.0         # paper, 3.2
  damping_time: 1.0e-3           # s, joint damper c = k * damping_time (assumption)
  contact_stiffness: 50.0        # N/m per node, penalty against lower roller and guide
  contact_damping: 0.02          # N s/m per node
  theta: 0.6                     # implicit weight (0.5 trapezoid .. 1 backward Euler)

guide:
  mu: 0.20                       # mu3, paper on the guide (assumption)
  drop_mm: 1.5                   # downstream guide below the nip line
  start_mm: 12.0                 # downstream guide starts past the nip line

encoders:
  pulses_per_rev: 2500           # x4 -> 10000 counts/rev

load_cells:
  rate: 80.0                     # Hz, HX711 high rate
  scale: 7400.0                  # counts/N (50 kg cell, 2 mV/V, gain 128)
  offset_left: 12000             # counts
  offset_right: -8000            # counts
  noise: 8.0                     # counts RMS

line_sensors:
  x_sensor_mm: -5.0              # 5 mm upstream of the nip line
  spacing_mm: 50.0               # the two sensors across the width
  spot_mm: 0.2                   # laser spot (paper, 4.1)
  threshold: 0.5                 # dark fraction of the spot that switches the output
  jitter: 1.0e-5                 # s, edge timestamp jitter (RMS)
  sheet_skew: 0.0                # rad
  line_sigma: 0.03               # printed spacing irregularity, fraction of the pitch

integration:
  max_substep: 2.0e-3            # s; the plant also limits the field/rotor travel per substep

testbed:                         # used only with profile: testbed; 0 switches an effect off
  daq_rate: 1000.0               # Hz, line sensors sampled by the DAQ (xPC Target base rate)
  sensor_response: 0.5e-3        # s, switching delay of the line sensors (1 kHz class)
  runout_driving_mm: 0.038       # eccentricity: 0.003 in (76 um) TIR, roller makers' standard / 2
  runout_driven_mm: 0.038
  runout_phase_driving: 0.0      # rad, where the high point is at shaft angle 0 (assumption)
  runout_phase_driven: 2.0       # rad
  adjuster_stiffness: 1000.0     # N/m, position adjuster's spring: 0.7 N at 0.7 mm (assumption)
  encoder_torque: 1.5e-4         # N m, running drag of each encoder; E40S starting torque <= 6e-3,
                                 # the paper's 0.1 N runs bound it below 3.4e-4 (docs/plant.md)
  encoder_inertia: 4.0e-6        # kg m^2, E40S rotor (<= 40 g cm^2)
  detent_torque: 0.0             # N m, off: its effect rests on the unmeasured em_damping (docs/plant.md)
