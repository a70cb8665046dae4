# fuzzy2: the paper's first controller (sec. 5.2): 2 inputs, 7 rules.
# Inputs: sheet velocity error e = target - v_sheet (m/s) and sheet acceleration a (m/s^2).
# Output: a roller-speed TRIM RATE (m/s^2). The controller integrates it every control period
# (trim += T * rate) and adds the trim to the feedforward target speed, so the law is a fuzzy
# PI in velocity form: integral action on e (slip is a steady offset, so only an accumulating
# trim can cancel it with zero steady-state error), damping from the sheet acceleration.
# The paper does not publish its MFs; these are designed (docs/fuzzy.md explains the choice).
# Membership functions and rules use scikit-fuzzy's vocabulary and parameter order; all
# universes are normalised to [-1, 1]; the scaling gains are explicit:
#   input:  normalised = gain * physical        output: physical = gain * normalised
name: fuzzy2
description: sheet velocity error and sheet acceleration -> roller-speed trim rate (7 rules)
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
