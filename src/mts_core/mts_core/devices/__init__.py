"""Device logic and Linux hardware backends of the rig's drivers (no ROS here).

Pure logic: :mod:`stepper` (speed to step rate, ramp, watchdog, e-stop), :mod:`encoder`
(counts to angle, velocity and surface speed with wrap-around), :mod:`load_cell` (counts to
force, the calibration file, tare and span). Hardware backends, each with a configurable
root so tests run against a fake tree: :mod:`pwm_sysfs`, :mod:`counter_sysfs`,
:mod:`iio_sysfs`. See docs/drivers.md.
"""
