# fuzzy4: the paper's second controller (sec. 5.2, experiments): 4 inputs, 12 rules.
# The paper added the driven-roller velocity and acceleration after seeing that the driven
# roller's speed pattern followed the paper's. The driven roller is turned by the sheet, so its
# encoder is a second view of the sheet's speed: fast (its velocity window is ~40 ms, against
# ~100 ms of counting and filtering on the line sensors) and fine (0.25 %), but biased (the
# driven roller lags the sheet by its drag's creep, a few %, and reads its own run-out).
# The design (docs/fuzzy.md, "fuzzy4 on the test-bed"):
# * the sheet error e is the only input that sets the steady state (rules 1-7, as fuzzy2),
#   with a gain low enough for the line sensors' lag: full scale 16.7 mm/s, a small-signal
#   trim-rate gain of about 5 (m/s^2)/(m/s) against ~16 for fuzzy2;
# * the driven roller's acceleration ad gives fast damping (rules 8, 9): integrated, a trim
#   rate against ad is a proportional feedback on the driven roller's speed, which sees a
#   disturbance of the sheet ~60 ms before the line sensors do; its bias integrates away;
# * the driven roller's velocity error ed acts only when it is far off (rules 10, 11: beyond
#   8 % of 60 mm/s, a start-up or a stall), outside the few % it lags the sheet, so that
#   bias cannot move the sheet's steady state; rule 12 holds when the driven roller is steady.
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
    gain: 60.0             # 1/(m/s): full scale at 16.7 mm/s of error (28 % of 60 mm/s)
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
    gain: 60.0             # 1/(m/s): same full scale as e
    universe: [-1.0, 1.0, 201]
    terms:
      NB: [trapmf, [-1.0, -1.0, -0.6, -0.3]]
      Z: [trimf, [-0.3, 0.0, 0.3]]
      PB: [trapmf, [0.3, 0.6, 1.0, 1.0]]
  - name: ad
    description: driven-roller surface acceleration
    unit: m/s^2
    gain: 20.0             # 1/(m/s^2): full scale at 0.05 m/s^2
    universe: [-1.0, 1.0, 201]
    terms:
      N: [trapmf, [-1.0, -1.0, -0.5, 0.0]]
      Z: [trimf, [-0.5, 0.0, 0.5]]
      P: [trapmf, [0.0, 0.5, 1.0, 1.0]]
outputs:
  - name: trim_rate
    description: rate of change of the roller-speed trim
    unit: m/s^2
    gain: 0.05             # m/s^2: full scale 50 mm/s per second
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
  - {if: "ad[N]", then: "trim_rate[PS]"}            # driven roller slowing: the sheet is, speed up now
  - {if: "ad[P]", then: "trim_rate[NS]"}            # driven roller speeding up: slow down now
  - {if: "ed[PB]", then: "trim_rate[PB]"}           # driven roller far below target (start-up, stall)
  - {if: "ed[NB]", then: "trim_rate[NB]"}           # driven roller far above target
  - {if: "ed[Z] & ad[Z]", then: "trim_rate[Z]"}     # driven roller near target and steady: hold
