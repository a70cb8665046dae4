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
"""

from __future__ import annotations

import math
import random
from bisect import bisect_right
from dataclasses import dataclass, field

from mts_core import lines
from mts_core.plant import contact
from mts_core.plant.config import G, PlantConfig
from mts_core.plant.devices import U32, LineSensorModel, hx711_counts
from mts_core.plant.flexible import SegmentChain, feed_floor

TWO_PI = 2.0 * math.pi
MAX_ELECTRICAL_ADVANCE = 1.0  # rad (electrical) of field or rotor travel per substep
DETENT_SUBSTEPS = 8  # substeps per detent period (a full step) when detent torque is on
MAX_NEWTON = 30  # Newton iterations for the nip forces per substep (1-2 in steady running)


class _Constants:
    """Flat copies of the parameters the inner loop reads (attribute look-ups are costly)."""

    def __init__(self, cfg: PlantConfig) -> None:
        mo, ro, co = cfg.motor, cfg.rollers, cfg.contact
        self.max_substep = cfg.integration.max_substep
        self.microsteps = mo.microsteps
        self.holding_torque = mo.holding_torque
        self.pullout_corner = mo.pullout_corner
        self.em_damping = mo.em_damping
        tb = cfg.testbed if cfg.profile == "testbed" else None
        enc_torque = tb.encoder_torque if tb is not None else 0.0
        # T_b1, T_b2 of eqs. (3) and (5); sgn() regularised over the shaft speed at which the
        # roller surface moves at coulomb_velocity
        self.bearing1 = contact.make_bearing(
            ro.bearing_torque_driving + enc_torque,
            ro.bearing_viscous_driving,
            co.coulomb_velocity / ro.radius_driving,
        )
        self.bearing2 = contact.make_bearing(
            ro.bearing_torque_driven + enc_torque,
            ro.bearing_viscous_driven,
            co.coulomb_velocity / ro.radius_driven,
        )
        self.v_eps = co.coulomb_velocity
        self.v_min = co.creep_speed_min
        self.mu3 = cfg.guide.mu
        self.length = cfg.sheet.length


@dataclass(slots=True)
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


@dataclass(slots=True)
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


class Plant:
    """The rig at the device level. Deterministic for a given config, seed and inputs.

    Args:
        config: validated parameters (:func:`mts_core.plant.config.load_plant_config`).
        seed: seeds the printed line pattern (``plant.lines``, the same for every sheet) and
            the device noise (load-cell noise, edge-time jitter).
    """

    def __init__(self, config: PlantConfig, seed: int = 0) -> None:
        self.config = config.validate()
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
        self.step_angle = TWO_PI / (mo.full_steps_per_rev * mo.microsteps)
        self.n_r = mo.full_steps_per_rev / 4.0
        self.counts_per_rev = 4 * cfg.encoders.pulses_per_rev
        self._counts_per_rad = self.counts_per_rev / TWO_PI
        self.normal_force = co.normal_force
        self._n_eff = co.normal_force  # N, the force the nip carries now (adjuster, run-out, sheet)
        self._set_contact()
        # flexible sheet
        fx = cfg.flexible
        self.chain: SegmentChain | None = None
        if sh.model == "flexible":
            self.chain = SegmentChain(
                fx, sh.ei, sh.mass_per_length, feed_floor(self.R2, cfg.guide.drop, cfg.guide.start)
            )
        # state
        self.t = 0.0
        self.theta1 = 0.0
        self.omega1 = 0.0
        self.theta2 = 0.0
        self.omega2 = 0.0
        self.s = 0.0
        self.v = 0.0
        self.a = 0.0
        self.sheet_present = False
        self.sheet_id = 0
        self._micro = 0  # field position, microsteps
        self._acc = 0.0  # fractional microsteps not yet issued
        self._k_wrap = 0
        self.lost_steps = 0
        self._F1 = self._F2 = self._F3 = 0.0
        self._F12 = 0.0  # N, roller-on-roller nip force (no sheet), warm start
        # (slip1, slip2, F1, F2, dF1, dF2) of the nip at the end of the last substep
        self._nip_prev: tuple[float, float, float, float, float, float] | None = None
        self._T_em = 0.0
        self._load_angle = 0.0
        self._next_conv = 1.0 / cfg.load_cells.rate
        self._k = _Constants(cfg)
        self._x_sensor = ls.x_sensor
        self._edge_cursor = [0, 0]  # per sensor: number of edges at or behind the spot
        self._jitter = ls.jitter

    def _set_contact(self) -> None:
        co = self.config.contact
        n = self._n_eff
        self._coulomb = co.law == "coulomb"
        self._mu1n = co.mu_driving * n
        self._mu2n = co.mu_driven * n
        self._murrn = co.mu_roller_roller * n
        self._c_creep = contact.creep_coefficient(
            n, co.creep_coefficient, co.normal_force_ref, co.creep_exponent
        )
        # roller on roller: the same creep limit xi_c (C scales with mu)
        ratio = co.mu_roller_roller / co.mu_driving if co.mu_driving > 0.0 else 1.0
        self._c_creep_rr = self._c_creep * ratio
        self._laws = (
            contact.make_law(
                self._mu1n, self._coulomb, self._c_creep, co.creep_speed_min, co.coulomb_velocity
            ),
            contact.make_law(
                self._mu2n, self._coulomb, self._c_creep, co.creep_speed_min, co.coulomb_velocity
            ),
            contact.make_law(
                self._murrn, self._coulomb, self._c_creep_rr, co.creep_speed_min, co.coulomb_velocity
            ),
        )

    def set_normal_force(self, normal_force: float) -> None:
        """Change N (N, >= 0), e.g. the position adjuster moved."""
        if not (math.isfinite(normal_force) and normal_force >= 0.0):
            raise ValueError(f"normal_force = {normal_force} N is below its limit 0 (or not finite)")
        self.normal_force = float(normal_force)
        self._n_eff = self.nip_force(self.theta1, self.theta2, self.sheet_in_nip)
        self._set_contact()

    def nip_force(self, theta1: float, theta2: float, sheet_in_nip: bool) -> float:
        """N, the normal force the nip carries at these shaft angles.

        Ideal plant: ``normal_force``. Test-bed: the position adjuster holds the driven shaft's
        height through a spring of stiffness k, so the force follows the rollers' run-out,
        N = N_set + k (e1 cos(theta1 + phi1) + e2 cos(theta2 + phi2)), and drops by k t while
        no sheet (thickness t) is in the nip. ``normal_force`` is the force with a sheet in the
        nip at mean radius (what the experiments set and the load cells read while feeding).
        """
        k = self._k_adj
        if k <= 0.0:
            return self.normal_force
        d = self._e1 * math.cos(theta1 + self._ph1) + self._e2 * math.cos(theta2 + self._ph2)
        if not sheet_in_nip:
            d -= self.config.sheet.thickness
        return max(0.0, self.normal_force + k * d)

    def surface_radii(self, theta1: float, theta2: float) -> tuple[float, float]:
        """m, contact radii (R1, R2) of the two rollers at these shaft angles (run-out)."""
        return (
            self.R1 + self._e1 * math.cos(theta1 + self._ph1),
            self.R2 + self._e2 * math.cos(theta2 + self._ph2),
        )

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
        u = self.s - self._x_sensor
        self._edge_cursor = [bisect_right(sens.positions, u) for sens in self._sensors]
        return self.sheet_id

    @property
    def sheet_in_nip(self) -> bool:
        return self.sheet_present and 0.0 <= self.s < self.config.sheet.length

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
        k = self._k
        if self._k_adj > 0.0:
            n_now = self.nip_force(self.theta1, self.theta2, self.sheet_in_nip)
            if n_now != self._n_eff:
                self._n_eff = n_now
                self._set_contact()
        R1, R2, J1, J2, m = self.R1, self.R2, self.J1, self.J2, self.m
        ecc1, ecc2, ph1, ph2 = self._e1, self._e2, self._ph1, self._ph2
        runout = ecc1 > 0.0 or ecc2 > 0.0
        detent = self._detent
        sa, n_r = self.step_angle, self.n_r
        w_c = step_rate * sa
        # substeps: at most max_substep, and at most MAX_ELECTRICAL_ADVANCE rad of field or rotor
        # travel (electrical) per substep, so a slipping rotor cannot alias onto the field
        w_max = max(abs(w_c), abs(self.omega1))
        n_sub = max(
            1, math.ceil(dt / k.max_substep - 1e-9), math.ceil(n_r * w_max * dt / MAX_ELECTRICAL_ADVANCE)
        )
        if self._detent > 0.0:  # resolve the detent's full-step period with DETENT_SUBSTEPS substeps
            n_sub = max(n_sub, math.ceil(4.0 * n_r * w_max * dt * DETENT_SUBSTEPS / TWO_PI))
        h = dt / n_sub
        f_full = abs(step_rate) / k.microsteps
        T_po = k.holding_torque / math.sqrt(1.0 + (f_full / k.pullout_corner) ** 2)
        c_d = k.em_damping if enabled else 0.0
        bearing1, bearing2, v_eps = k.bearing1, k.bearing2, k.v_eps
        mu3, length = k.mu3, k.length
        mu1n, mu2n, murrn = self._mu1n, self._mu2n, self._murrn
        law1, law2, law_rr = self._laws
        chain = self.chain
        mu_n3_rigid = mu3 * m * G
        t0 = self.t
        s_hist = [self.s]
        present = self.sheet_present
        v_start = self.v
        micro, acc = self._micro, self._acc
        fast = abs(step_rate) * h > 1.0
        th1, om1, th2, om2, s, v = self.theta1, self.omega1, self.theta2, self.omega2, self.s, self.v
        F1, F2 = self._F1, self._F2  # warm start of the nip forces
        F3 = T_em = 0.0
        for _ in range(n_sub):
            if runout:  # contact radii at the substep's start (the run-out turns once per rev)
                R1 = self.R1 + ecc1 * math.cos(th1 + ph1)
                R2 = self.R2 + ecc2 * math.cos(th2 + ph2)
            # --- field and motor torque (linearised in omega1')
            if enabled:
                acc += step_rate * h
                whole = int(acc)
                micro += whole
                acc -= whole
                # the field stands on whole microsteps; when several are issued per substep the
                # staircase is not resolved and the field is taken as the ideal ramp
                # linearised about the rotor coasting at its present speed (exact in steady
                # running, however many microsteps pass per substep)
                e = n_r * ((micro + acc if fast else micro) * sa - th1 - h * om1)
                T0 = T_po * math.sin(e)
                k_m = T_po * n_r * math.cos(e)
                if k_m < 0.0:
                    k_m = 0.0
                T0 += k_m * h * om1
                if detent > 0.0:  # detent torque: a full-step period (4 per electrical cycle)
                    T0 -= detent * math.sin(4.0 * n_r * th1)
            else:
                micro = round(th1 / sa)
                acc = 0.0
                self._k_wrap = 0
                T0 = k_m = 0.0
            # bearings: Coulomb (regularised) + viscous, linearised
            Tb1, dTb1 = bearing1(om1)
            Tb2, dTb2 = bearing2(om2)
            a1 = J1 / h + k_m * h + c_d + dTb1
            r1 = J1 / h * om1 + T0 + c_d * w_c - Tb1 + dTb1 * om1 + load_torque
            a3 = J2 / h + dTb2
            r3 = J2 / h * om2 - Tb2 + dTb2 * om2
            if present and 0.0 <= s < length:
                # rolling speeds of the two contacts, frozen over the step
                vroll1 = 0.5 * (abs(R1 * om1) + abs(v))
                vroll2 = 0.5 * (abs(R2 * om2) + abs(v))
                mu_n3 = mu_n3_rigid if chain is None else mu3 * self._guide_normal()
                if v > v_eps:
                    F30, D3 = mu_n3, 0.0
                elif v < -v_eps:
                    F30, D3 = -mu_n3, 0.0
                else:
                    D3 = mu_n3 / v_eps
                    F30 = D3 * v
                # With the nip forces F1, F2 as inputs the step is linear:
                #   a1 om1' = r1 - R1 F1,  a2 v' = r2 + F1 - F2,  a3 om2' = r3 + R2 F2,
                # so the new slips are n = c - W F (W: the nip's compliance). Solve
                # F = law(c - W F) by Newton in F (bounded by mu N), warm-started.
                a2 = m / h + D3
                r2 = m / h * v - F30 + D3 * v + sheet_force
                u1 = R1 * R1 / a1
                u2 = 1.0 / a2
                u3 = R2 * R2 / a3
                W11, W12, W22 = u1 + u2, -u2, u2 + u3
                cc1 = R1 * r1 / a1 - r2 * u2
                cc2 = r2 * u2 - R2 * r3 / a3
                pv = self._nip_prev
                if pv is not None:
                    # predictor: the laws linearised at the previous step's slips
                    p1, p2, P1, P2, Q1, Q2 = pv
                    j11 = 1.0 + Q1 * W11
                    j12 = Q1 * W12
                    j21 = Q2 * W12
                    j22 = 1.0 + Q2 * W22
                    b1 = P1 + Q1 * (cc1 - p1)
                    b2 = P2 + Q2 * (cc2 - p2)
                    det = j11 * j22 - j12 * j21
                    F1 = min(max((j22 * b1 - j12 * b2) / det, -mu1n), mu1n)
                    F2 = min(max((j11 * b2 - j21 * b1) / det, -mu2n), mu2n)
                n1 = cc1 - W11 * F1 - W12 * F2
                n2 = cc2 - W12 * F1 - W22 * F2
                G1, E1, _ = law1(n1, vroll1)
                G2, E2, _ = law2(n2, vroll2)
                q1, q2 = F1 - G1, F2 - G2
                res = abs(q1) + abs(q2)
                tol = 1e-12 + 1e-8 * (mu1n + mu2n)
                for _newton in range(MAX_NEWTON):
                    if res <= tol:
                        break
                    # Jacobian I + diag(E) W
                    j11 = 1.0 + E1 * W11
                    j12 = E1 * W12
                    j21 = E2 * W12
                    j22 = 1.0 + E2 * W22
                    det = j11 * j22 - j12 * j21
                    d1 = -(j22 * q1 - j12 * q2) / det
                    d2 = -(j11 * q2 - j21 * q1) / det
                    lam = 1.0
                    for _ls in range(8):  # backtracking: the residual must fall
                        f1 = min(max(F1 + lam * d1, -mu1n), mu1n)
                        f2 = min(max(F2 + lam * d2, -mu2n), mu2n)
                        m1 = cc1 - W11 * f1 - W12 * f2
                        m2 = cc2 - W12 * f1 - W22 * f2
                        g1, e1, _ = law1(m1, vroll1)
                        g2, e2, _ = law2(m2, vroll2)
                        nres = abs(f1 - g1) + abs(f2 - g2)
                        if nres < res:
                            break
                        lam *= 0.5
                    F1, F2, E1, E2, q1, q2, res = f1, f2, e1, e2, f1 - g1, f2 - g2, nres
                    G1, G2, n1, n2 = g1, g2, m1, m2
                self._nip_prev = (n1, n2, G1, G2, E1, E2)
                v_n = (r2 + F1 - F2) / a2
                om1_n = (r1 - R1 * F1) / a1
                om2_n = (r3 + R2 * F2) / a3
                F3 = F30 + D3 * (v_n - v)
            else:
                # rollers touch each other: F12 = law(R1 omega1 - R2 omega2) drives the lower one;
                # slip n = c - w F12, solved for F12 by safeguarded Newton (g(F) increasing)
                vroll = 0.5 * (abs(R1 * om1) + abs(R2 * om2))
                w = R1 * R1 / a1 + R2 * R2 / a3
                c0 = R1 * r1 / a1 - R2 * r3 / a3
                lo, hi = -murrn, murrn
                F0 = min(max(self._F12, lo), hi)
                for _newton in range(MAX_NEWTON + 20):
                    G0, E0, _ = law_rr(c0 - w * F0, vroll)
                    q0 = F0 - G0
                    if abs(q0) <= 1e-12 + 1e-8 * murrn:
                        break
                    if q0 > 0.0:
                        hi = F0
                    else:
                        lo = F0
                    Fn = F0 - q0 / (1.0 + E0 * w)
                    F0 = Fn if lo < Fn < hi else 0.5 * (lo + hi)
                self._F12 = F0
                self._nip_prev = None
                om1_n = (r1 - R1 * F0) / a1
                om2_n = (r3 + R2 * F0) / a3
                F1 = F2 = 0.0
                if present and s < 0.0:
                    v_n = R1 * om1_n  # the upstream feeder pushes at the roller surface speed
                    F3 = 0.0
                elif present:
                    # coasting on the guide: set-valued Coulomb friction, it stops and sticks
                    F3 = mu_n3_rigid if v > 0.0 else -mu_n3_rigid
                    v_n = v - h * F3 / m
                    if v == 0.0 or v_n * v < 0.0:
                        v_n = 0.0
                        F3 = m * v / h
                else:
                    v_n = 0.0
                    F3 = 0.0
            T_em = T0 - k_m * h * om1_n
            # positions: backward Euler for the rotor (consistent with the motor's implicit
            # spring), trapezoidal for the driven shaft and the sheet (exact under constant
            # acceleration; nothing stiff depends on them)
            th1 += h * om1_n
            th2 += 0.5 * h * (om2 + om2_n)
            if present:
                s += 0.5 * h * (v + v_n)
                s_hist.append(s)
            om1, om2, v = om1_n, om2_n, v_n
            if enabled:
                e = n_r * ((micro + acc if fast else micro) * sa - th1)
                kw = round(e / TWO_PI)
                if kw != self._k_wrap:
                    self.lost_steps += 4 * abs(kw - self._k_wrap)
                    self._k_wrap = kw
                self._load_angle = e - TWO_PI * kw
            else:
                self._load_angle = 0.0
        self.theta1, self.omega1, self.theta2, self.omega2, self.s, self.v = th1, om1, th2, om2, s, v
        if chain is not None and present:
            # the overhang is stepped once per sample (its modes are slow next to the
            # motor's); it feeds N3 back to the next sample's substeps
            if 0.0 <= s < length:
                L_seg = chain.L
                n_free = min(int(s / L_seg), chain.n_segments - 1)
                chain.set_free(n_free)
                chain.base_x = s - n_free * L_seg
                n_ch = max(1, math.ceil(dt / k.max_substep - 1e-9))
                for _ in range(n_ch):
                    chain.step(dt / n_ch, (v - v_start) / dt)
            elif chain.n:
                chain.reset()
        self._micro, self._acc = micro, acc
        self.a = (v - v_start) / dt if present else 0.0
        self._F1, self._F2, self._F3, self._T_em = F1, F2, F3, T_em
        t1 = t0 + dt
        self.t = t1
        cpr = self._counts_per_rad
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
            self._edges(t0, h, s_hist) if present else [],
            self._truth(th1, om1, om2, s, v, present, length),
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

    def _edges(self, t0: float, h: float, s_hist: list[float]) -> list[tuple[float, int, bool]]:
        x0 = self._x_sensor
        u_a, u_b = s_hist[0] - x0, s_hist[-1] - x0
        out: list[tuple[float, int, bool]] = []
        cur = self._edge_cursor
        for idx, sens in enumerate(self._sensors):
            pos = sens.positions
            c = cur[idx]  # edges at or behind the spot: pos[:c] <= u_a < pos[c:]
            if u_b >= u_a:
                if c >= len(pos) or pos[c] > u_b:
                    continue  # the next edge ahead is not reached
            elif c == 0 or pos[c - 1] <= u_b:
                continue  # moving back, the edge behind is not reached
            cur[idx] = bisect_right(pos, u_b)
            for k in range(len(s_hist) - 1):
                for frac, rising in sens.crossings(s_hist[k] - x0, s_hist[k + 1] - x0):
                    out.append((t0 + h * (k + frac), idx, rising))
        t_end = t0 + h * (len(s_hist) - 1)
        if out:
            jit = self._jitter
            if jit > 0.0:
                gauss = self._rng.gauss
                out = [(min(max(te + gauss(0.0, jit), t0), t_end), i, r) for te, i, r in out]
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
        pending.sort()
        n = bisect_right(pending, (t_end + 1e-12, 2, True))
        out, self._pending_edges = pending[:n], pending[n:]
        return out

    def truth(self) -> PlantTruth:
        """The true state now."""
        return self._truth(
            self.theta1,
            self.omega1,
            self.omega2,
            self.s,
            self.v,
            self.sheet_present,
            self.config.sheet.length,
        )

    def _truth(
        self, th1: float, om1: float, om2: float, s: float, v: float, present: bool, length: float
    ) -> PlantTruth:
        r1, r2 = self.surface_radii(th1, self.theta2)
        vr1 = r1 * om1
        if not present:
            v = s = 0.0
        slip = vr1 - v
        return PlantTruth(
            self.sheet_id,
            present and 0.0 <= s < length,
            s,
            v,
            self.a,
            vr1,
            r2 * om2,
            slip,
            100.0 * slip / vr1 if abs(vr1) > 1e-9 else 0.0,
            self._n_eff,
            self._F1,
            self._F2,
            self._F3,
            self._T_em,
            self._load_angle,
            self.lost_steps,
        )
