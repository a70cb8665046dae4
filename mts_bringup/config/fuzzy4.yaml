# fuzzy4: the paper's second controller (sec. 5.2, experiments): 4 inputs, 12 rules.
# The paper added the driven-roller velocity and acceleration after seeing that the driven
# roller's speed pattern followed the paper's. The driven roller is turned by the sheet, so its
# encoder is a second, fast, high-resolution view of the sheet speed. Here it is used so that it
# can only ACT IN TRANSIENTS: rules 8-11 fire only for a large driven-roller error, and rule 12
# (driven roller on target and steady -> hold) adds mass at zero only. At steady state the
# trim-rate balance is set by rules 1-7 on the sheet error alone, so a small steady difference
# between driven-roller and sheet speed cannot bias the sheet speed: zero steady-state error.
# Inputs: e = target - v_sheet (m/s), a = sheet acceleration (m/s^2),
#         ed = target - v_driven (driven-roller surface speed error, m/s), ad = driven-roller
#         surface acceleration (m/s^2). Output: trim rate (m/s^2), integrated by the controller.
name: fuzzy4
description: sheet and driven-roller velocity error and acceleration -> roller-speed trim rate (12 rules)
and: min
or: max
inputs:
  - name: e
    description: sheet velocity error, target - v_sheet
    unit: m/s
    gain: 200.0            # 1/(m/s): full scale at 5 mm/s of error (about 8 % of 60 mm/s)
    universe: [-1.0, 1.0, 201]
    terms:
      NB: [trapmf, [-1.0, -1.0, -0.6, -0.3]]
      NS: [trimf, [-0.6, -0.3, 0.0]]
      Z: [trimf, [-0.3, 0.0, 0.3]]
      PS: [trimf, [0.0, 0.3, 0.6]]
      PB: [trapmf, [0.3, 0.6, 1.0, 1.0]]
  - name: a
    description: sheet acceleration along the feed direction
    unit: m/s^2
    gain: 1.0              # 1/(m/s^2): full scale at 1 m/s^2
    universe: [-1.0, 1.0, 201]
    terms:
      N: [trapmf, [-1.0, -1.0, -0.5, 0.0]]
      Z: [trimf, [-0.5, 0.0, 0.5]]
      P: [trapmf, [0.0, 0.5, 1.0, 1.0]]
  - name: ed
    description: driven-roller surface speed error, target - R2 * omega2
    unit: m/s
    gain: 200.0            # 1/(m/s): same full scale as e
    universe: [-1.0, 1.0, 201]
    terms:
      NB: [trapmf, [-1.0, -1.0, -0.6, -0.3]]
      Z: [trimf, [-0.3, 0.0, 0.3]]
      PB: [trapmf, [0.3, 0.6, 1.0, 1.0]]
  - name: ad
    description: driven-roller surface acceleration
    unit: m/s^2
    gain: 1.0
    universe: [-1.0, 1.0, 201]
    terms:
      N: [trapmf, [-1.0, -1.0, -0.5, 0.0]]
      Z: [trimf, [-0.5, 0.0, 0.5]]
      P: [trapmf, [0.0, 0.5, 1.0, 1.0]]
outputs:
  - name: trim_rate
    description: rate of change of the roller-speed trim
    unit: m/s^2
    gain: 0.05             # m/s^2: full scale 50 mm/s per second (near zero, about 10 (m/s^2)/(m/s) of e)
    universe: [-1.0, 1.0, 201]
    defuzzify: centroid
    no_fire: 0.0           # no rule fired: hold the trim (the flag is reported)
    terms:
      NB: [trimf, [-1.0, -1.0, -0.5]]
      NS: [trimf, [-1.0, -0.5, 0.0]]
      Z: [trimf, [-0.5, 0.0, 0.5]]
      PS: [trimf, [0.0, 0.5, 1.0]]
      PB: [trimf, [0.5, 1.0, 1.0]]
rules:
  - {if: "e[NB]", then: "trim_rate[NB]"}            # sheet far too fast: slow the rollers hard
  - {if: "e[NS]", then: "trim_rate[NS]"}
  - {if: "e[Z] & a[N]", then: "trim_rate[PS]"}      # on target but decelerating: anticipate
  - {if: "e[Z] & a[Z]", then: "trim_rate[Z]"}       # on target and steady: hold the trim
  - {if: "e[Z] & a[P]", then: "trim_rate[NS]"}      # on target but accelerating: anticipate
  - {if: "e[PS]", then: "trim_rate[PS]"}
  - {if: "e[PB]", then: "trim_rate[PB]"}            # sheet far too slow (slip): speed up hard
  - {if: "ed[PB] & ad[N]", then: "trim_rate[PB]"}   # driven roller well below target and falling
  - {if: "ed[NB] & ad[P]", then: "trim_rate[NB]"}   # driven roller well above target and rising
  - {if: "ed[PB] & ad[Z]", then: "trim_rate[PS]"}   # driven roller persistently well below target
  - {if: "ed[NB] & ad[Z]", then: "trim_rate[NS]"}
  - {if: "ed[Z] & ad[Z]", then: "trim_rate[Z]"}     # driven roller on target and steady: be gentle
