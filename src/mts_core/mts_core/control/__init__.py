"""Roller-speed control laws (ROS-free): open_loop, pi, fuzzy2, fuzzy4, slipmap (LAWS).

One :class:`Controller` runs every law the same way, once per sample::

    command, step = controller.step(t, sheet, rollers)      # step: a ControlStep

and takes a new configuration bumplessly with ``controller.reconfigure(config)``. The laws
are classes of :mod:`mts_core.control.laws`, one each, registered by name (``LAWS``).
The modules, each importing only those before it: :mod:`~mts_core.control.slipmap`
(:class:`SlipMap`), :mod:`~mts_core.control.laws`, :mod:`~mts_core.control.config`
(configuration, samples, :class:`ControlStep`), :mod:`~mts_core.control.controller`; this
package only re-exports their public names.

``sheet`` is anything with ``t`` (s, the sample instant), ``velocity`` (m/s),
``acceleration`` (m/s^2) and ``sheet_present``; ``rollers`` anything with ``t``,
``driving`` and ``driven`` (surface speeds, m/s); either may be None (absent).

The command is ``feedforward + trim`` with feedforward = target sheet speed (m/s):

* open_loop: trim = 0 (the sheet runs slow by the slip);
* pi: trim = kp*e + ki*integral(e), e = target - v_sheet;
* fuzzy2 / fuzzy4: the rule base gives a trim RATE (m/s^2) that is integrated,
  trim += dt * rate (a fuzzy PI in velocity form: zero steady-state error against a
  constant slip). fuzzy4 adds the driven-roller surface-speed error (target - v_driven) and
  its acceleration (a filtered finite difference of the driven speed).

* slipmap: the paper's "compensation method" made a law: the feedforward is the roller speed
  a slip map says the sheet needs to move at the target under the set normal force
  (:class:`SlipMap`, built from ``mts sweep`` results), and trim = ki_map * integral(e) corrects
  what the map does not know (a slow integrator: the line sensors lag, docs/fuzzy.md).

Then saturation to [min_speed, max_speed] and a rate limit max_rate (m/s^2) on the command.
Integration stops while the command is clipped in the direction it would grow (anti-windup),
and |trim| <= trim_limit. Stale input -- no sheet, sheet_present false, or sheet (or, for
fuzzy4, roller) data older than stale_timeout -- holds the command bumplessly (feedforward
plus the trim learned so far, frozen; the trim is reset only after the sheet has been absent
for ``hold_time``: the sheet's tail is still in the nip when its last printed line has passed
the sensors) and sets ``stale_input``. Non-finite inputs are dropped
and counted (``invalid_inputs``) and treated as stale for that step. If no fuzzy rule fires,
the trim rate is the rule base's documented no-fire value (0: hold) and ``no_rule_fired``
is set. ``step`` never raises on bad sample data.
"""

from mts_core.control.config import (
    ControllerConfig,
    ControlStep,
    RollerSample,
    RollersLike,
    SheetLike,
    SheetSample,
)
from mts_core.control.controller import Controller
from mts_core.control.laws import CONTROLLERS
from mts_core.control.slipmap import SlipMap

__all__ = [
    "CONTROLLERS",
    "ControlStep",
    "Controller",
    "ControllerConfig",
    "RollerSample",
    "RollersLike",
    "SheetLike",
    "SheetSample",
    "SlipMap",
]
