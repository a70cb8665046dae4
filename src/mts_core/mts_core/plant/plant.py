"""The simulated plant: stepper drive, two roller shafts, the nip, the sheet, the devices.

Geometry. ``s`` (m) is the sheet's leading edge relative to the nip line, positive
downstream. A line at distance ``u`` from the leading edge is under line sensor 0 when
``s - u = x_sensor`` (x_sensor = -5 mm: upstream of the nip); sensor 1, ``spacing`` across the
width, sees the lines shifted by ``spacing * tan(sheet_skew)``.

Sheet life. :meth:`Plant.feed_sheet` places the leading edge ``start_gap`` upstream of the nip;
an upstream feeder pushes it at the driving-roller surface speed (kinematically) until the
leading edge reaches the nip line, where the nip grips it and the dynamics take over. The sheet
is in the nip while ``0 <= s < length``; after its trailing edge passes the nip it coasts to a
stop on the guide under Coulomb friction. Without a sheet the rollers touch each other.

Dynamics (paper, eqs. 3-8, with signs such that both surface speeds are positive when feeding
and every friction force is positive when it drives the sheet forward / resists it):

    J1 omega1' = T_em + T_d - T_b1 - R1 F_k1                  (3)  J1 = J_rotor + I_G1 + shaft
    m  v'      = F_k1 - F_k2 - F_k3                           (4)
    J2 omega2' = R2 F_k2 - T_b2                               (5)  J2 = I_G2 + shaft

with ``I_G = n_pairs M R^2 / 2``, F_k1 = law(R1 omega1 - v), F_k2 = law(v - R2 omega2) (the
driven roller is dragged by the sheet) and F_k3 = mu3 N3 sgn(v). ``law`` is the creep law or the
paper's Coulomb law (:mod:`mts_core.plant.contact`). The three roller pairs share the normal
force N; the nip's friction limit is mu N. The stepper: the field stands at an integer number
of microsteps (a microstep is 2 pi / (full_steps_per_rev * microsteps)); the rotor feels
T_em = T_po(f) sin(N_r (theta_field - theta1)) with N_r = full_steps_per_rev / 4 rotor teeth and
the pull-out torque T_po(f) = T_hold / sqrt(1 + (f / f_c)^2) falling with the full-step rate f;
a load angle beyond +-pi loses one electrical cycle (4 full steps). Integration: linearly
implicit backward Euler on (omega1, v, omega2) with the nip, guide and motor slopes (the nip
creep is stiff: its time constant is microseconds), substeps of at most ``max_substep``.
The sample step's sub-steps are :mod:`mts_core.plant.kernel` (compiled by numba; the same
source run by the interpreter is the reference, ``backend="python"``).
"""

from __future__ import annotations

import math
import random
from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mts_core import lines
from mts_core.plant import kernel as K
from mts_core.plant.config import G, PlantConfig
from mts_core.plant.devices import U32, LineSensorModel, gauss, hx711_counts
from mts_core.plant.flexible import SegmentChain, feed_floor
from mts_core.values import frozen_reduce

TWO_PI = 2.0 * math.pi


# The two result classes of a sample write their __init__ out: mypyc compiles that one into
# a native constructor (40 ns), where the one @dataclass generates at import runs as Python
# (400 ns for the truth's 16 fields, a tenth of a sample). @dataclass still gives repr, ==,
# fields() and replace().
@dataclass(init=False)
class PlantTruth:
    """Ground truth of one sample (SI). Mirrors mts_interfaces/PlantTruth."""

    sheet_id: int  # 1, increments at every feed_sheet()
    sheet_in_nip: bool  # any part of the sheet between the rollers
    sheet_position: float  # m, s: leading edge past the nip line
    sheet_velocity: float  # m/s
    sheet_acceleration: float  # m/s^2
    driving_roller_speed: float  # m/s, R1 omega1
    driven_roller_speed: float  # m/s, R2 omega2
    slip: float  # m/s, driving_roller_speed - sheet_velocity
    slip_percent: float  # %, 100 slip / driving_roller_speed (0 when the roller is still)
    normal_force: float  # N, total nip normal force
    friction_driving: float  # N, F_k1
    friction_driven: float  # N, F_k2
    friction_guide: float  # N, F_k3
    motor_torque: float  # N m, electromagnetic torque on the rotor
    load_angle: float  # rad, electrical lag of the rotor behind the field, wrapped to (-pi, pi]
    lost_steps: int  # 1, full steps lost since start

    def __init__(
        self, sheet_id: int, sheet_in_nip: bool, sheet_position: float, sheet_velocity: float,
        sheet_acceleration: float, driving_roller_speed: float, driven_roller_speed: float, slip: float,
        slip_percent: float, normal_force: float, friction_driving: float, friction_driven: float,
        friction_guide: float, motor_torque: float, load_angle: float, lost_steps: int,
    ) -> None:  # fmt: skip
        self.sheet_id = sheet_id
        self.sheet_in_nip = sheet_in_nip
        self.sheet_position = sheet_position
        self.sheet_velocity = sheet_velocity
        self.sheet_acceleration = sheet_acceleration
        self.driving_roller_speed = driving_roller_speed
        self.driven_roller_speed = driven_roller_speed
        self.slip = slip
        self.slip_percent = slip_percent
        self.normal_force = normal_force
        self.friction_driving = friction_driving
        self.friction_driven = friction_driven
        self.friction_guide = friction_guide
        self.motor_torque = motor_torque
        self.load_angle = load_angle
        self.lost_steps = lost_steps

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return frozen_reduce(self)  # pickled and copied compiled as interpreted


@dataclass(init=False)
class PlantSample:
    """What the devices report for one sample period, plus the truth at its end.

    Attributes:
        t: s, end of the period.
        encoder_counts: uint32 x4 counts, (driving, driven).
        load_cells: int24 ADC counts (left, right) of the newest conversion that completed
            during the period, or None when none did (conversions at ``load_cells.rate``).
        load_cell_t: s, instant of that conversion (None with load_cells).
        line_edges: edges during the period, oldest first: (t_edge s, sensor 0|1, rising).
        truth: the plant's true state at ``t``.
    """

    t: float
    encoder_counts: tuple[int, int]
    load_cells: tuple[int, int] | None
    load_cell_t: float | None
    line_edges: list[tuple[float, int, bool]]
    truth: PlantTruth = field(repr=False)

    def __init__(
        self, t: float, encoder_counts: tuple[int, int], load_cells: tuple[int, int] | None,
        load_cell_t: float | None, line_edges: list[tuple[float, int, bool]], truth: PlantTruth,
    ) -> None:  # fmt: skip
        self.t = t
        self.encoder_counts = encoder_counts
        self.load_cells = load_cells
        self.load_cell_t = load_cell_t
        self.line_edges = line_edges
        self.truth = truth

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return frozen_reduce(self)


class Plant:
    """The rig at the device level. Deterministic for a given config, seed and inputs.

    Args:
        config: validated parameters (:func:`mts_core.plant.config.load_plant_config`).
        seed: seeds the printed line pattern (``plant.lines``, the same for every sheet) and
            the device noise (load-cell noise, edge-time jitter).
        backend: the sample step's build (:func:`mts_core.plant.kernel.backend_of`): ``auto``
            (numba when it imports), ``numba`` or ``python`` (the reference: the same source
            run by the interpreter); None: ``MTS_PLANT_BACKEND``, else ``auto``.
    """

    # the state the integrator carries, an attribute each over one float64 array (properties,
    # not a descriptor class: mypyc compiles this module, mts_core.compiled)
    @property
    def theta1(self) -> float:
        """rad, the driving shaft's angle."""
        return float(self._st[K.S_TH1])

    @theta1.setter
    def theta1(self, value: float) -> None:
        self._st[K.S_TH1] = value

    @property
    def omega1(self) -> float:
        """rad/s, the driving shaft's rate."""
        return float(self._st[K.S_OM1])

    @omega1.setter
    def omega1(self, value: float) -> None:
        self._st[K.S_OM1] = value

    @property
    def theta2(self) -> float:
        """rad, the driven shaft's angle."""
        return float(self._st[K.S_TH2])

    @theta2.setter
    def theta2(self, value: float) -> None:
        self._st[K.S_TH2] = value

    @property
    def omega2(self) -> float:
        """rad/s, the driven shaft's rate."""
        return float(self._st[K.S_OM2])

    @omega2.setter
    def omega2(self, value: float) -> None:
        self._st[K.S_OM2] = value

    @property
    def s(self) -> float:
        """m, the sheet's leading edge past the nip line."""
        return float(self._st[K.S_S])

    @s.setter
    def s(self, value: float) -> None:
        self._st[K.S_S] = value

    @property
    def v(self) -> float:
        """m/s, the sheet's speed."""
        return float(self._st[K.S_V])

    @v.setter
    def v(self, value: float) -> None:
        self._st[K.S_V] = value

    def __init__(self, config: PlantConfig, seed: int = 0, backend: str | None = None) -> None:
        self.config = config.validate()
        self._kernel, self.backend = K.backend_of(backend)
        self.seed = int(seed)
        cfg = self.config
        mo, ro, co, sh = cfg.motor, cfg.rollers, cfg.contact, cfg.sheet
        self.lines = lines.generate(seed=self.seed, sigma_frac=cfg.line_sensors.line_sigma)
        self._rng = random.Random(f"mts-plant-noise-{self.seed}")
        ls = cfg.line_sensors
        self._sensors = (
            LineSensorModel(self.lines, ls.spot, ls.threshold, 0.0),
            LineSensorModel(self.lines, ls.spot, ls.threshold, ls.spacing * math.tan(ls.sheet_skew)),
        )
        # one workspace array (kernel.sample, kernel.workspace): the integrator's state, the
        # kernel's constants, both sensors' edges as rows of one (4, n) part, the edges a
        # sample's search finds (read whole, tolist: 100 ns for 2 edges, 375 for 16; made for
        # a sample's usual two, one a sensor) and the sheet's position at each substep boundary,
        # as views of it; grown (_resize) for a sample that takes or crosses more
        s0, s1 = self._sensors
        n_line = len(s0.positions)
        self._buf = np.zeros(K.N_STATE + K.N_PARAMS + 4 * n_line + K.E_SLOTS * 2 + 64)
        self._buf[K.N_STATE + K.P_NLINE], self._buf[K.N_STATE + K.P_ECAP] = n_line, 2
        self._views()
        self._lines[:] = np.array([s0.positions, s0.starts, s1.positions, s1.starts], dtype=np.float64)
        # constants
        self.R1, self.R2 = ro.radius_driving, ro.radius_driven
        self.I_G1 = ro.n_pairs * ro.roller_mass * self.R1**2 / 2.0  # eq. (3)
        self.I_G2 = ro.n_pairs * ro.roller_mass * self.R2**2 / 2.0  # eq. (5)
        # the test-bed profile (docs/plant.md, "The test-bed profile"): None on the ideal plant
        tb = cfg.testbed if cfg.profile == "testbed" else None
        self.testbed = tb
        enc_inertia = tb.encoder_inertia if tb is not None else 0.0
        self.J1 = mo.rotor_inertia + self.I_G1 + ro.shaft_inertia + enc_inertia
        self.J2 = self.I_G2 + ro.shaft_inertia + enc_inertia
        # run-out: the contact radius of an eccentric roller is R + e cos(theta + phase)
        self._e1 = tb.runout_driving if tb is not None else 0.0
        self._e2 = tb.runout_driven if tb is not None else 0.0
        self._ph1 = tb.runout_phase_driving if tb is not None else 0.0
        self._ph2 = tb.runout_phase_driven if tb is not None else 0.0
        self._k_adj = tb.adjuster_stiffness if tb is not None else 0.0
        self._detent = tb.detent_torque if tb is not None else 0.0
        self._daq_period = 1.0 / tb.daq_rate if tb is not None and tb.daq_rate > 0.0 else 0.0
        self._sensor_delay = tb.sensor_response if tb is not None else 0.0
        self._pending_edges: list[tuple[float, int, bool]] = []  # acquired after this sample's end
        self._last_tick = [-1, -1]  # per sensor: DAQ sample index of the last reported edge
        self.m = sh.mass
        self._length = sh.length  # m, the sheet's
        self.step_angle = TWO_PI / (mo.full_steps_per_rev * mo.microsteps)
        self.n_r = mo.full_steps_per_rev / 4.0
        self.counts_per_rev = 4 * cfg.encoders.pulses_per_rev
        self._counts_per_rad = self.counts_per_rev / TWO_PI
        self.normal_force = co.normal_force
        self._set_constants()
        self._set_nip(co.normal_force)
        # flexible sheet
        fx = cfg.flexible
        self.chain: SegmentChain | None = None
        if sh.model == "flexible":
            self.chain = SegmentChain(
                fx,
                sh.ei,
                sh.mass_per_length,
                feed_floor(self.R2, cfg.guide.drop, cfg.guide.start),
                backend=self.backend,
            )
        # state (the integrator's in self._st, at rest)
        self.t = 0.0
        self.a = 0.0
        self.sheet_present = False
        self.sheet_id = 0
        self._next_conv = 1.0 / cfg.load_cells.rate
        self._x_sensor = ls.x_sensor
        # the line sensors' search (kernel.line_edges, run by kernel.sample after the
        # substeps): the cursors and the gate in the state (no sheet yet: the gate is everything)
        self._st[K.S_GLO], self._st[K.S_GHI] = -math.inf, math.inf
        # the first call compiles the step (or loads it from numba's cache) now, at
        # construction, not at the first sample of a run: on a scratch copy of the workspace
        self._kernel.sample(self._buf.copy(), 0.0, True, 0.002, 0.0, 0.0, True, 0.0, 0.0, 0.0)
        self._advance = K.entry(self._kernel, "sample")
        st, _, lines_, out, hist = K.REFERENCE.workspace(self._buf.copy())
        self._kernel.line_edges(st, lines_, hist, 2, 0.0, 0.0, 0.001, out)  # (a grown buffer's search)
        self._line_edges = K.entry(self._kernel, "line_edges")
        self._jitter = ls.jitter

    def _views(self) -> None:
        """The workspace's parts as views of ``self._buf`` (kernel.workspace), and what the
        step reads back after each sample: the state's first N_READ slots (a tolist of 15
        values, not 33)."""
        self._st, self._p, self._lines, self._ebuf, self._hist = K.REFERENCE.workspace(self._buf)
        self._read = self._buf[: K.N_READ]

    def _resize(self, edges: int | None = None, substeps: int | None = None) -> None:
        """A new workspace with room for ``edges`` edges found a sample and ``substeps``
        substep positions (None: as now; a racing rotor takes more substeps, or crosses more
        edges, than the old one holds): the state, the constants, the lines and the history
        carried over."""
        a = K.N_STATE + K.N_PARAMS
        old_buf, old_lines, old_hist = self._buf, self._lines, self._hist
        n_line = int(old_lines.shape[1])
        e_cap = int(self._ebuf.shape[0]) // K.E_SLOTS if edges is None else edges
        n_hist = int(old_hist.shape[0]) if substeps is None else substeps
        self._buf = np.zeros(a + 4 * n_line + K.E_SLOTS * e_cap + n_hist)
        self._buf[:a] = old_buf[:a]
        self._buf[K.N_STATE + K.P_ECAP] = e_cap
        self._views()
        self._lines[:] = old_lines
        m = min(n_hist, int(old_hist.shape[0]))
        self._hist[:m] = old_hist[:m]

    def _set_constants(self) -> None:
        """The kernel's constants that do not follow the nip force (``self._p``)."""
        cfg = self.config
        mo, ro, co = cfg.motor, cfg.rollers, cfg.contact
        tb = self.testbed
        enc_torque = tb.encoder_torque if tb is not None else 0.0
        p = self._p
        p[K.P_R1], p[K.P_R2], p[K.P_J1], p[K.P_J2], p[K.P_M] = self.R1, self.R2, self.J1, self.J2, self.m
        p[K.P_E1], p[K.P_E2], p[K.P_PH1], p[K.P_PH2] = self._e1, self._e2, self._ph1, self._ph2
        p[K.P_DETENT] = self._detent
        p[K.P_SA], p[K.P_NR], p[K.P_MICROSTEPS] = self.step_angle, self.n_r, mo.microsteps
        p[K.P_HOLD], p[K.P_CORNER], p[K.P_EMD] = mo.holding_torque, mo.pullout_corner, mo.em_damping
        p[K.P_MAXSUB] = cfg.integration.max_substep
        # T_b1, T_b2 of eqs. (3) and (5); sgn() regularised over the shaft speed at which the
        # roller surface moves at coulomb_velocity
        for (t_c, c_v, w_eps), (i_t, i_v, i_w, i_s) in (
            ((ro.bearing_torque_driving + enc_torque, ro.bearing_viscous_driving,
              co.coulomb_velocity / ro.radius_driving), (K.P_BT1, K.P_BV1, K.P_BW1, K.P_BS1)),
            ((ro.bearing_torque_driven + enc_torque, ro.bearing_viscous_driven,
              co.coulomb_velocity / ro.radius_driven), (K.P_BT2, K.P_BV2, K.P_BW2, K.P_BS2)),
        ):  # fmt: skip
            p[i_t], p[i_v], p[i_w], p[i_s] = t_c, c_v, w_eps, t_c / w_eps + c_v
        p[K.P_VEPS], p[K.P_VMIN] = co.coulomb_velocity, co.creep_speed_min
        p[K.P_LENGTH] = cfg.sheet.length
        p[K.P_MUN3] = cfg.guide.mu * self.m * G  # the rigid sheet's mu N3 (wholly on the guide)
        self._mu_n3_rigid = float(p[K.P_MUN3])
        p[K.P_COULOMB] = 1.0 if co.law == "coulomb" else 0.0
        p[K.P_NSET], p[K.P_KADJ], p[K.P_THICK] = self.normal_force, self._k_adj, cfg.sheet.thickness
        p[K.P_MUD], p[K.P_MUV], p[K.P_MURR] = co.mu_driving, co.mu_driven, co.mu_roller_roller
        p[K.P_RRRATIO] = co.mu_roller_roller / co.mu_driving if co.mu_driving > 0.0 else 1.0
        p[K.P_CREF], p[K.P_NREF], p[K.P_CEXP] = co.creep_coefficient, co.normal_force_ref, co.creep_exponent

    def set_normal_force(self, normal_force: float) -> None:
        """Change N (N, >= 0), e.g. the position adjuster moved."""
        if not (math.isfinite(normal_force) and normal_force >= 0.0):
            raise ValueError(f"normal_force = {normal_force} N is below its limit 0 (or not finite)")
        self.normal_force = float(normal_force)
        self._p[K.P_NSET] = self.normal_force
        self._set_nip(self.nip_force(self.theta1, self.theta2, self.sheet_in_nip))

    def _set_nip(self, n: float) -> None:
        """The nip carries ``n`` N now: its contacts' constants follow."""
        self._st[K.S_NEFF] = n
        K.REFERENCE.set_contact(self._p, n)  # (interpreted: a compiled one would cost a cache load)

    @property
    def _n_eff(self) -> float:
        """N, the force the nip carries now (adjuster, run-out, sheet)."""
        return float(self._st[K.S_NEFF])

    def nip_force(self, theta1: float, theta2: float, sheet_in_nip: bool) -> float:
        """N, the normal force the nip carries at these shaft angles.

        Ideal plant: ``normal_force``. Test-bed: the position adjuster holds the driven shaft's
        height through a spring of stiffness k, so the force follows the rollers' run-out,
        N = N_set + k (e1 cos(theta1 + phi1) + e2 cos(theta2 + phi2)), and drops by k t while
        no sheet (thickness t) is in the nip. ``normal_force`` is the force with a sheet in the
        nip at mean radius (what the experiments set and the load cells read while feeding).
        """
        if self._k_adj <= 0.0:
            return self.normal_force
        return float(K.REFERENCE.nip_force(self._p, float(theta1), float(theta2), bool(sheet_in_nip)))

    def feed_sheet(self) -> int:
        """Place a new sheet ``start_gap`` upstream of the nip, pushed by the feeder at the
        driving-roller surface speed until the nip grips it. Returns the new sheet id."""
        self.sheet_id += 1
        self.sheet_present = True
        self.s = -self.config.sheet.start_gap
        self.v = self.R1 * self.omega1
        self.a = 0.0
        if self.chain is not None:
            self.chain.reset()
        # the cursors and the gate (interpreted: once a sheet)
        K.REFERENCE.line_cursors(self._st, self._lines, self.s - self._x_sensor)
        return self.sheet_id

    @property
    def lost_steps(self) -> int:
        """Full steps lost since start (a load angle beyond +-pi loses 4)."""
        return int(self._st[K.S_LOST])

    @property
    def sheet_in_nip(self) -> bool:
        return self.sheet_present and 0.0 <= self.s < self._length

    # --- contact helpers ----------------------------------------------------------------
    def _guide_normal(self) -> float:
        """N3 in N: the rigid sheet lies wholly on the guide; the flexible one carries the
        weight of its upstream part on the upstream guide plus the floor reaction under its
        overhang (the nip carries the rest)."""
        w = self.m * G
        if self.chain is None or not self.sheet_in_nip:
            return w
        length = self.config.sheet.length
        return w * max(length - self.s, 0.0) / length + self.chain.contact_force

    # --- stepping -----------------------------------------------------------------------
    def step(
        self, step_rate: float, enabled: bool, dt: float, load_torque: float = 0.0, sheet_force: float = 0.0
    ) -> PlantSample:
        """Advance one sample period.

        Args:
            step_rate: microsteps/s of the drive, signed (positive = feeding).
            enabled: False: coils off (no torque, the field follows the rotor).
            dt: s, the sample period (> 0); divided into substeps of at most max_substep.
            load_torque: N m, an extra torque on the driving shaft, positive in the feeding
                direction (a disturbance; tests use it as a constant driving torque).
            sheet_force: N, an extra force on the sheet while it is in the nip, positive in the
                feeding direction (a downstream pair pulling, negative: holding it back).
        """
        if not math.isfinite(step_rate):
            raise ValueError(f"step_rate must be finite, got {step_rate}")
        if not math.isfinite(load_torque):
            raise ValueError(f"load_torque must be finite, got {load_torque}")
        if not math.isfinite(sheet_force):
            raise ValueError(f"sheet_force must be finite, got {sheet_force}")
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive finite number of seconds, got {dt}")
        chain = self.chain
        present = self.sheet_present
        # the guide's mu N3 over the period: the rigid sheet wholly on it; the flexible one
        # from its overhang's floor reaction of the last sample
        mu_n3 = self._mu_n3_rigid if chain is None else self.config.guide.mu * self._guide_normal()
        t0 = self.t
        rate, on, h_dt = float(step_rate), bool(enabled), float(dt)
        tl, fs = float(load_torque), float(sheet_force)
        # typed: compiled, the values below are native ints and doubles, not boxed objects
        # every operation on which is a generic call (0.3 us of a sample)
        x0 = self._x_sensor
        n_hist: int = self._advance(self._buf, rate, on, h_dt, tl, fs, present, mu_n3, x0, t0)
        if n_hist < 0:  # more substeps than the buffer holds (a racing rotor): grow it, once
            self._resize(substeps=2 * -n_hist)
            n_hist = self._advance(self._buf, rate, on, h_dt, tl, fs, present, mu_n3, x0, t0)
        x: list[float] = self._read.tolist()
        th1, th2, s, v = x[K.S_TH1], x[K.S_TH2], x[K.S_S], x[K.S_V]
        v_start = x[K.S_V0]
        length = self._length
        if chain is not None and present:
            # the overhang is stepped once per sample (its modes are slow next to the
            # motor's); it feeds N3 back to the next sample's substeps
            if 0.0 <= s < length:
                L_seg = chain.L
                n_free = min(int(s / L_seg), chain.n_segments - 1)
                chain.set_free(n_free)
                chain.base_x = s - n_free * L_seg
                n_ch = max(1, math.ceil(dt / self.config.integration.max_substep - 1e-9))
                for _ in range(n_ch):
                    chain.step(dt / n_ch, (v - v_start) / dt)
            elif chain.n:
                chain.reset()
        self.a = (v - v_start) / dt if present else 0.0
        t1 = t0 + dt
        self.t = t1
        cpr = self._counts_per_rad
        # the line edges the kernel's search found (none when the sample ends with both spots
        # inside the gate, as in most samples); nothing to do without them when no acquired
        # edge waits to be reported (the DAQ's pending ones)
        n_edge = int(x[K.S_NEDGE])
        if self._next_conv > t1 + 1e-12:
            cells, t_conv = None, None
        else:
            cells = self._load_cells(t1)
            t_conv = self._last_conv_t
        return PlantSample(
            t1,
            (math.floor(th1 * cpr) & U32, math.floor(th2 * cpr) & U32),  # devices.encoder_count
            cells,
            t_conv,
            self._edges(t0, dt / (n_hist - 1), n_hist, n_edge)
            if present and (n_edge or self._pending_edges)
            else [],
            self._truth(x, present, length),
        )

    _last_conv_t: float | None = None

    def _load_cells(self, t1: float) -> tuple[int, int] | None:
        if self._next_conv > t1 + 1e-12:
            self._last_conv_t = None
            return None
        lc = self.config.load_cells
        period = 1.0 / lc.rate
        while self._next_conv + period <= t1 + 1e-12:
            self._next_conv += period  # only the newest conversion of the period is read
        tc = self._next_conv
        self._next_conv += period
        self._last_conv_t = tc
        half = 0.5 * self._n_eff
        return (
            hx711_counts(half, lc.offset_left, lc.scale, lc.noise, self._rng),
            hx711_counts(half, lc.offset_right, lc.scale, lc.noise, self._rng),
        )

    def _edges(self, t0: float, h: float, n_hist: int, n: int) -> list[tuple[float, int, bool]]:
        """The line edges the sensors saw while the sheet went through the positions of
        ``self._hist[:n_hist]``, in substeps of ``h`` s from ``t0``: the ``n`` the kernel's
        search found (kernel.sample's line_edges: cursors, gate and crossings without a Python
        object; minus their count when the edge buffer was too small: grown here and searched
        again) and the acquisition's pending edges. Here the tuples of the edges found, their
        jitter, drawn in the search's order (sensor 0's, then 1's, each as crossed: the noise
        stream as it always was), and the acquisition."""
        out: list[tuple[float, int, bool]] = []
        t_end = t0 + h * (n_hist - 1)
        if n:
            if n < 0:  # more edges than the buffer holds (a racing rotor): the search changed nothing
                self._resize(edges=2 * -n)
                st, lines, hist, x0 = self._st, self._lines, self._hist, self._x_sensor
                n = self._line_edges(st, lines, hist, n_hist, x0, t0, h, self._ebuf)
            if n:
                e: list[float] = self._ebuf.tolist()
                jit = self._jitter
                rng = self._rng
                for k in range(0, K.E_SLOTS * n, K.E_SLOTS):
                    te = e[k]
                    if jit > 0.0:  # one draw an edge, in the order found, clamped to the period
                        te = min(max(te + gauss(rng, 0.0, jit), t0), t_end)
                    out.append((te, int(e[k + 1]), e[k + 2] > 0.0))
                out.sort()
        if self._daq_period > 0.0 or self._sensor_delay > 0.0:
            return self._acquire(out, t_end)
        return out

    def _acquire(self, edges: list[tuple[float, int, bool]], t_end: float) -> list[tuple[float, int, bool]]:
        """The test-bed's acquisition of the line sensors: each output switches
        ``sensor_response`` after its spot crosses an edge, and the DAQ sees the switch at its
        next sample instant, k / daq_rate (so an edge time is known only to the sample). Two
        switches of one sensor within one DAQ sample cancel (the DAQ never sees the pulse).
        Edges acquired after this sample period's end are reported with the next one."""
        T = self._daq_period
        pending = self._pending_edges
        for te, i, r in edges:
            ta = te + self._sensor_delay
            if T > 0.0:
                tick = math.ceil(ta / T - 1e-9)
                if tick == self._last_tick[i] and pending and pending[-1][1] == i:
                    pending.pop()  # rising and falling in one DAQ sample: the DAQ saw no change
                    self._last_tick[i] = -1
                    continue
                self._last_tick[i] = tick
                ta = tick * T
            pending.append((ta, i, r))
        if len(pending) > 1:  # (one edge: sorted; the sort's call is a tenth of a microsecond)
            pending.sort()
        # those acquired by the period's end: the sorted list's head. (ta, i, r) sorts before
        # (due, 2, True) exactly when ta <= due (sensors are 0 and 1), so none are due when the
        # first is not (nothing new and nothing due: most samples that get here), and all are
        # when the last is (most samples with edges: no bisection, no slices)
        due = t_end + 1e-12
        if not pending or pending[0][0] > due:
            return []
        if pending[-1][0] <= due:
            self._pending_edges = []
            return pending
        n = bisect_right(pending, (due, 2, True))
        out, self._pending_edges = pending[:n], pending[n:]
        return out

    def truth(self) -> PlantTruth:
        """The true state now."""
        return self._truth(self._read.tolist(), self.sheet_present, self._length)

    def _truth(self, x: list[float], present: bool, length: float) -> PlantTruth:
        """The truth from the state's first values ``x`` (``self._read.tolist()``)."""
        s, v = (x[K.S_S], x[K.S_V]) if present else (0.0, 0.0)
        vr1 = x[K.S_VR1]
        slip = vr1 - v
        return PlantTruth(
            self.sheet_id,
            present and 0.0 <= s < length,
            s,
            v,
            self.a,
            vr1,
            x[K.S_VR2],
            slip,
            100.0 * slip / vr1 if abs(vr1) > 1e-9 else 0.0,
            x[K.S_NEFF],
            x[K.S_F1],
            x[K.S_F2],
            x[K.S_F3],
            x[K.S_TEM],
            x[K.S_LOAD],
            int(x[K.S_LOST]),
        )
