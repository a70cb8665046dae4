"""Harnesses that run the core's models together, outside the ROS graph.

Not parts of the rig: a node never imports them. Experiments, calibration on the simulated
rig, tests and benchmarks do.

* :mod:`.closed_loop`: plant + devices + estimator + controller in one loop, the lockstep
  graph's core-only twin (``run_closed_loop``);
* :mod:`.edges`: exact line-sensor edge streams for a known sheet motion, the estimator's
  independent reference;
* :mod:`.calibration_run`: one sheet past the sensors on the simulated plant
  (``simulate_run``), for ``mts calibrate lut --sim``.
"""
