"""The fused estimator (mts_core.estimation.fused) on exact synthetic data: a sheet at a known
speed under the line sensors (mts_core.simulation.edges) and a driven roller that creeps behind
it and is eccentric, read through the encoder's own channel (counts, M-method velocity)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.control.config import paper_settings
from mts_core.devices.encoder import COUNTS_PER_REV, EncoderChannel
from mts_core.estimation.counting import CountingEstimator, make_estimator
from mts_core.estimation.estimator import JOINED_QUALITY, MEASUREMENT_QUALITY, EstimatorConfig
from mts_core.estimation.fused import FusedConfig, FusedEstimator
from mts_core.estimation.lut import LineTable
from mts_core.estimation.stage import EstimatorStage
from mts_core.lines import generate
from mts_core.simulation.edges import add_specks, constant_speed, edges

R = 0.010  # m, the driven roller's nominal radius
T = 0.002  # s, the sample period


def _table() -> LineTable:
    return LineTable.from_pattern(generate(seed=0))


def _roller_angle(u: np.ndarray, creep: float, ecc: float, phase: float) -> np.ndarray:
    """Shaft angle at which the sheet coordinate under the roller is ``u`` (m): the roller rolls
    on the sheet with radius R (1 - creep) + ecc cos(theta + phase), so
    u = R (1 - creep) theta + ecc (sin(theta + phase) - sin(phase))."""
    a = R * (1.0 - creep)
    theta = u / a
    for _ in range(6):  # Newton: the map is monotone (ecc << a)
        f = a * theta + ecc * (np.sin(theta + phase) - math.sin(phase)) - u
        theta -= f / (a + ecc * np.cos(theta + phase))
    return theta


def _run(
    speed: float = 0.06,
    seconds: float = 4.0,
    creep: float = 0.002,
    ecc: float = 38e-6,
    phase: float = 2.0,
    fused: FusedConfig | None = None,
    encoder_until: float = math.inf,
    est: FusedEstimator | None = None,
    specks: tuple[float, ...] = (),
    speck_sensor: int = 0,
    t0: float = 0.0,
    theta0: float = 0.0,
    glitch: tuple[int, float] | None = None,
) -> tuple[FusedEstimator, np.ndarray, np.ndarray, np.ndarray]:
    """One sheet at ``speed`` through the stage, as the core loop wires it; returns the
    estimator and, per sample, t, the estimated velocity and quality. ``glitch``: (sample,
    rate rad/s) handed to the estimator in place of the encoder's rate at that sample."""
    table = _table()
    if est is None:
        est = make_estimator(EstimatorConfig(table=table), "fused", fused=fused or FusedConfig())
        assert isinstance(est, FusedEstimator)
    stage = EstimatorStage(est)
    u_start = -2e-3  # m: the sheet's leading edge 2 mm before sensor 0
    stream = edges(table, constant_speed(speed, seconds, u0=u_start))
    if specks:
        stream = add_specks(stream, np.array(specks), 1e-4, sensor=speck_sensor)
    stream.t += t0
    enc = EncoderChannel()
    n = int(round(seconds / T))
    out_t, out_v, out_q = np.zeros(n), np.zeros(n), np.zeros(n)
    j = 0
    for k in range(n):
        t = t0 + (k + 1) * T
        batch = []
        while j < len(stream) and stream.t[j] <= t:
            batch.append((float(stream.t[j]), int(stream.sensor[j]), bool(stream.rising[j])))
            j += 1
        e = stage.on_sample(t, batch)
        out_t[k], out_v[k], out_q[k] = t, e.velocity, e.quality
        if t - t0 <= encoder_until:
            theta = theta0 + float(_roller_angle(np.array([speed * (t - t0)]), creep, ecc, phase)[0])
            s = enc.update(int(round(theta / (2 * math.pi) * COUNTS_PER_REV)) % 2**32, t)
            assert s is not None
            rate = glitch[1] if glitch is not None and k == glitch[0] else s.velocity
            stage.on_encoder(t, s.position, rate)
    return est, out_t, out_v, out_q


def _rms_pct(v: np.ndarray, speed: float, smooth: int = 1) -> float:
    """RMS error in %, of the ``smooth``-sample moving average (the counts' quantisation is
    white: averaged away over 50 ms, where a run-out ripple once per turn, 1 Hz, is not)."""
    if smooth > 1:
        v = np.convolve(v, np.ones(smooth) / smooth, mode="valid")
    return float(100.0 * np.sqrt(np.mean((v - speed) ** 2)) / speed)


def test_the_fused_estimate_is_the_sheet_speed_to_a_few_hundredths_of_a_percent() -> None:
    est, t, v, q = _run()
    late = t > 1.5
    assert _rms_pct(v[late], 0.06) < 0.25  # each sample: the counts' quantisation
    assert _rms_pct(v[late], 0.06, smooth=25) < 0.05
    # the fit holds the roller's creep and its run-out (amplitude, as the roller was made)
    assert est.slip == pytest.approx(0.002, abs=2e-4)
    assert est.runout[0] == pytest.approx(38e-6, rel=0.25)


def test_without_the_run_out_learned_its_ripple_stays_in_the_estimate() -> None:
    """The ablation: the same run with learn_runout off carries the eccentric radius's
    +-0.38 % once-per-turn ripple (0.27 % RMS), which the learned harmonic removes."""
    _, t, v, _ = _run(fused=FusedConfig(learn_runout=False))
    assert _rms_pct(v[t > 1.5], 0.06, smooth=25) > 0.2
    _, t, v, _ = _run(ecc=0.0, fused=FusedConfig(learn_runout=False))
    assert _rms_pct(v[t > 1.5], 0.06, smooth=25) < 0.05  # no run-out: nothing to learn


def test_the_estimate_is_a_measurement_from_the_first_edges_where_counting_is_blind() -> None:
    """The counting method needs its whole window (0.5 s) after the first line; the fused
    estimate is a measurement, within 0.5 %, 50 ms after it."""
    table = _table()
    est, t, v, q = _run(seconds=1.0)
    first = t[q > 0.0][0]
    soon = (t > first + 0.05) & (t < first + 0.5)
    assert np.all(q[soon] >= MEASUREMENT_QUALITY)
    assert np.max(np.abs(v[soon] - 0.06)) / 0.06 < 0.005
    counting = CountingEstimator(EstimatorConfig(table=table))
    _, t, v, q = _run(seconds=1.0, est=FusedEstimator(counting, FusedConfig(encoder_stale=1e-3)))
    assert not np.any(q[(t > first + 0.05) & (t < first + 0.45)] >= MEASUREMENT_QUALITY)


def test_a_silent_encoder_leaves_the_line_channels_estimate() -> None:
    _, t, v, q = _run(seconds=3.0, encoder_until=1.5)
    after = t > 1.5 + FusedConfig().encoder_stale + T
    line = CountingEstimator(EstimatorConfig(table=_table()))
    _, t2, v2, q2 = _run(seconds=3.0, est=FusedEstimator(line, FusedConfig()), encoder_until=0.0)
    np.testing.assert_allclose(v[after], v2[after], rtol=0, atol=1e-12)
    np.testing.assert_allclose(q[after], q2[after], rtol=0, atol=1e-12)


def test_bad_encoder_samples_are_ignored_and_a_joined_sheet_stays_no_measurement() -> None:
    est = make_estimator(EstimatorConfig(table=_table()), "fused")
    assert isinstance(est, FusedEstimator)
    est.on_encoder(0.0, 0.0, 6.0)
    for bad in ((math.nan, 1.0, 6.0), (0.002, math.inf, 6.0), (0.002, 1.0, math.nan), (-1.0, 1.0, 6.0)):
        est.on_encoder(*bad)
    assert len(est._enc) == 1
    # an estimator started with a sheet under the sensors: its first edge is not line 0's
    stage = EstimatorStage(est)
    qs = []
    for k in range(1, 200):
        t = k * T
        es = [(t - 1e-4, 0, k % 2 == 1)] if k % 5 == 0 else []
        qs.append(stage.on_sample(t, es).quality)
        stage.on_encoder(t, 6.0 * t, 6.0)
    assert max(qs) <= JOINED_QUALITY


def test_fused_config_refuses_bad_settings_naming_them() -> None:
    with pytest.raises(ValueError, match="slow_channel"):
        FusedConfig(slow_channel="median")
    with pytest.raises(ValueError, match="edge_noise"):
        FusedConfig(edge_noise=0.0)
    with pytest.raises(ValueError, match="scale_walk"):
        FusedConfig(scale_walk=-1.0)


# --- the operating point, closed loop on the test-bed (core engine) ---------------
def _point(controller: str, estimator: str, **kw: object) -> dict[str, float]:
    from mts_core.experiment import Experiment, run_experiment

    params = tuple(kw.items())
    return run_experiment(
        Experiment(
            controller=controller,
            profile="testbed",
            estimator=estimator,
            normal_force=0.7,
            target=0.06,
            estimator_params=params,
            # the paper's controller, not the fused estimate's defaults (ESTIMATOR_DEFAULTS)
            controller_params=tuple(sorted(paper_settings().items())),
        )  # fmt: skip
    )


@pytest.mark.parametrize("controller", ["fuzzy2", "fuzzy4"])
def test_the_papers_unchanged_fuzzy_laws_hold_the_true_sheet_speed_on_the_fused_estimate(
    controller: str,
) -> None:
    """0.7 N, 60 mm/s, the paper's sensors (DAQ-sampled line sensors, encoders), the
    test-bed's run-out, adjuster and drag: the TRUE sheet speed, steady RMS <= 0.3 %,
    |mean| <= 0.2 %, whole sheet (0.5 s after the first line until the tail leaves the nip)
    <= 0.5 %. On the paper's counted lines the same laws fail it (fuzzy2 about 10 % steady,
    fuzzy4 about 1.07 % whole-sheet, blind while the window fills)."""
    m = _point(controller, "fused")
    assert m["true_steady_rms_pct"] <= 0.3
    assert abs(m["true_steady_mean_pct"]) <= 0.2
    assert m["true_whole_rms_pct"] <= 0.5
    c = _point(controller, "counting")
    assert c["true_steady_rms_pct"] > 0.3 or c["true_whole_rms_pct"] > 0.5


def test_the_fused_estimate_at_the_operating_point_needs_its_slow_channel() -> None:
    """Attribution: the line edges are what makes the driven roller's speed the sheet's. With
    the fit's scale frozen at a radius 1 % off (its prior, no walk, a prior so tight the
    edges cannot move it) the sheet runs 1 % off target."""
    m = _point("fuzzy2", "fused", roller_radius=0.0101, scale_prior=1e-5, scale_walk=0.0)
    assert abs(m["true_steady_mean_pct"]) > 0.5


def test_a_second_sheet_keeps_the_rollers_scale_and_run_out_and_takes_its_own_offsets() -> None:
    """The fit's scale and run-out are the roller's: a second sheet, its leading edge at
    another place on the roller, is a measurement from its first edge (the first sheet's
    scale), its position its own; the acceleration does not carry the first sheet's speed."""
    est, t, v, q = _run(seconds=6.0)
    creep, (amp, _) = est.slip, est.runout
    # the same roller: its high point at the same absolute shaft angle
    est2, t2, v2, q2 = _run(seconds=3.0, est=est, t0=20.0, theta0=123.4, phase=2.0 + 123.4)
    assert est2 is est and est.line.sheets == 2
    first = np.nonzero(q2 > 0.0)[0][0]
    assert q2[first + 5] >= MEASUREMENT_QUALITY
    assert abs(v2[first + 5] - 0.06) / 0.06 < 0.003  # the carried scale: right at once
    assert est.slip == pytest.approx(creep, abs=1e-4) and est.runout[0] == pytest.approx(amp, rel=0.2)
    assert _rms_pct(v2[t2 > 21.0], 0.06, smooth=25) < 0.05


@pytest.mark.parametrize("sensor", [0, 1])
def test_a_count_that_slipped_is_taken_again_and_does_not_bend_the_rollers_scale(sensor: int) -> None:
    """A speck in a gap is two switches the counting channel takes as a line: every later
    edge sits a line and a gap off. The fit rejects those edges (fit_outlier) and, after
    OUTLIER_RUN in a row on that sensor (the other's good edges come between), takes that
    sensor's offset again (fit_reanchored): the speed stays right and the scale the roller's."""
    _, t, v, _ = _run(seconds=4.0)
    clean = _rms_pct(v[t > 2.5], 0.06, smooth=25)
    est, t, v, q = _run(seconds=4.0, specks=(2.0053,), speck_sensor=sensor)
    assert est.counts.get("fit_reanchored", 0) == 1, est.counts
    assert est.counts.get("fit_outlier", 0) <= 5, est.counts
    assert est.slip == pytest.approx(0.002, abs=3e-4)
    assert _rms_pct(v[t > 2.5], 0.06, smooth=25) < clean + 0.02


def test_the_fit_learns_the_driving_shafts_harmonic_beside_its_own() -> None:
    """AngleFit with ``other``: positions made of both shafts' first harmonics (the driving
    shaft 8 % ahead, as a creeping nip turns it) are fitted to the edges' noise, each harmonic
    where it was put; without the second shaft's terms the fit cannot follow them and leaves
    tens of micrometres."""
    from mts_core.estimation.anglefit import AngleFit

    rng = np.random.default_rng(3)
    a, p, q, u, w = 0.0092, 30e-6, -20e-6, 90e-6, 40e-6
    theta = np.linspace(0.0, 30.0, 3000)
    phi = 1.08 * theta + 0.5
    x = 1e-3 + a * theta + p * np.sin(theta) + q * np.cos(theta) + u * np.sin(phi) + w * np.cos(phi)
    z = x + rng.normal(0.0, 2e-6, x.size)
    both = AngleFit(R, 0.2, 100e-6, 2e-6, 0.0, 0.0, channels=1, other=True, other_prior=300e-6)
    one = AngleFit(R, 0.2, 100e-6, 2e-6, 0.0, 0.0, channels=1)
    res_both, res_one = [], []
    for th, ph, zi, xi in zip(theta, phi, z, x, strict=True):
        both.update(float(th), 0, float(zi), float(ph))
        one.update(float(th), 0, float(zi))
        res_both.append(both.position(float(th), 0, float(ph)) - xi)
        res_one.append(one.position(float(th)) - xi)
    assert both.harmonics() == pytest.approx((p, q), abs=2e-6)
    assert both.other_harmonics() == pytest.approx((u, w), abs=2e-6)
    assert both.scale == pytest.approx(a, rel=1e-5)
    late = slice(2000, None)
    assert np.sqrt(np.mean(np.square(res_both[late]))) < 2e-6
    assert np.sqrt(np.mean(np.square(res_one[late]))) > 20e-6
    # a sample without the driving shaft's angle: its terms left out, the rest unchanged
    assert both.position(1.0, 0, math.nan) == pytest.approx(
        both.position(1.0, 0, 0.3) - u * math.sin(0.3) - w * math.cos(0.3), abs=1e-7
    )


def test_the_fit_learns_the_driven_rollers_inertia_from_a_sheet_that_speeds_up() -> None:
    """AngleFit with ``inertia``: a sheet whose roller speeds up from 20 to 150 mm/s and back
    creeps by J alpha / (R C) more while it does, so the position carries (J / C) omega^2 / 2
    over the line (b = J / C 1.7e-5 m s^2, the test-bed's at 0.2 N). The fit finds b and
    follows the positions to the edges' noise; without the term its harmonics take the curve
    up and leave tens of micrometres (the swing of a first sheet's start)."""
    from mts_core.estimation.anglefit import AngleFit

    rng = np.random.default_rng(5)
    a, p, q, b = 0.0111, 30e-6, -20e-6, 1.7e-5
    t = np.linspace(0.0, 4.0, 4000)
    omega = 2.0 + 13.0 * np.sin(np.pi * t / 4.0) ** 2  # rad/s: 20 -> 150 -> 20 mm/s on 10 mm
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * np.diff(t))])
    x = 1e-3 + a * theta + p * np.sin(theta) + q * np.cos(theta) + b * 0.5 * omega**2
    z = x + rng.normal(0.0, 2e-6, x.size)
    with_term = AngleFit(R, 0.2, 100e-6, 2e-6, 0.0, 0.0, channels=1, inertia=True, inertia_prior=2e-5)
    without = AngleFit(R, 0.2, 100e-6, 2e-6, 0.0, 0.0, channels=1)
    res_with, res_without = [], []
    for th, om, zi, xi in zip(theta, omega, z, x, strict=True):
        with_term.update(float(th), 0, float(zi), omega=float(om))
        without.update(float(th), 0, float(zi))
        res_with.append(with_term.position(float(th), 0, omega=float(om)) - xi)
        res_without.append(without.position(float(th)) - xi)
    assert with_term.inertia_coefficient == pytest.approx(b, rel=0.02)
    assert with_term.scale == pytest.approx(a, rel=1e-4)
    late = slice(1000, None)
    assert np.sqrt(np.mean(np.square(res_with[late]))) < 2e-6
    assert np.sqrt(np.mean(np.square(res_without[late]))) > 20e-6
    # its velocity, d/dt of b omega^2 / 2
    assert with_term.inertia_velocity(10.0, 50.0) == pytest.approx(with_term.inertia_coefficient * 500.0)
    assert without.inertia_coefficient == 0.0 and without.inertia_velocity(10.0, 50.0) == 0.0


def test_the_fit_recovers_the_plants_inertia_over_its_creep_coefficient() -> None:
    """Three sheets at 150 mm/s through the loop (fuzzy4, test-bed): the b the fit learns
    from the edges is the plant's driven-side inertia (its rollers, the shaft and the
    encoder's rotor) over the nip's creep coefficient at that force, which the estimator is
    never told, within 35 % at 0.3 and 0.7 N (0.96-1.03 and 0.76-0.87 of it, seeds 0-1, when
    this test was written). A model-consistency check with a physical reading, and where it
    does not hold: at 0.2 N b reads 1.21-1.27 of J / C (the creep law's slope falls as the
    creep nears its limit, so the local C is smaller); at 1.0 N 0.61-0.69, and at 120 mm/s
    0.22-0.98 falling with the force (accelerations too small there to move b far from its
    prior's 0)."""
    from mts_core.plant import Plant, load_plant_config
    from mts_core.simulation.closed_loop import run_closed_loop

    cfg = load_plant_config(None, {"profile": "testbed"})
    J = Plant(cfg).J2  # the driven shaft's: its rollers, the shaft and the encoder's rotor
    for force in (0.3, 0.7):
        run = run_closed_loop("fuzzy4", normal_force=force, target=0.15, seconds=16.0, profile="testbed",
                              estimator="fused", scenario="sheet_train")  # fmt: skip
        assert isinstance(run.estimator, FusedEstimator)
        C = (
            cfg.contact.creep_coefficient
            * (force / cfg.contact.normal_force_ref) ** cfg.contact.creep_exponent
        )
        assert run.estimator.fit.inertia_coefficient == pytest.approx(J / C, rel=0.35), force


# The fused defaults before the load cells' force fed the slip map (force_feedforward, with the
# run-out feed-forward bounded at 0.5 %): the controller these estimator mechanisms were shown to
# win points for. With the force's feed-forward the controller no longer leans on them at these
# points (pi at 0.3 N / 120 mm/s 0.12 / 0.26 % without the inertia; fuzzy2 at 0.5 N / 150 mm/s
# 0.14 / 0.50 %): each still improves the estimate (the tests above), but the points are won by
# the force (docs/fuzzy.md, "The nip force's feed-forward"). Its run-out feed-forward learned at
# up to 1.8 per second (the fused defaults' 0.9 came after the force's feed-forward).
BEFORE_FORCE = (("force_feedforward", False), ("runout_limit", 0.02), ("runout_max_rate", 1.8))


def _inertia_point(controller: str, force: float, speed: float, inertia: bool) -> tuple[float, float]:
    from mts_core.experiment import Experiment, run_experiment

    m = run_experiment(
        Experiment(controller=controller, profile="testbed", estimator="fused", normal_force=force, target=speed,
                   estimator_params=(("learn_inertia", inertia),), controller_params=BEFORE_FORCE)
    )  # fmt: skip
    return float(m["true_steady_rms_pct"]), float(m["true_whole_rms_pct"])


@pytest.mark.parametrize(
    ("controller", "force", "speed"), [("fuzzy4", 0.25, 0.135), ("fuzzy2", 0.5, 0.15), ("pi", 0.3, 0.12)]
)
def test_the_driven_rollers_inertia_wins_each_law_a_point_at_speed(
    controller: str, force: float, speed: float
) -> None:
    """Seed 0, each law on the fused estimate with its defaults before the force's feed-forward
    (BEFORE_FORCE): with the inertia learned the
    point meets the bars, without it the whole sheet misses (when this test was written,
    steady / whole %: fuzzy4 0.16 / 0.28 against 0.12 / 0.60, fuzzy2 0.17 / 0.31 against
    0.37 / 1.05, pi 0.19 / 0.26 against 0.14 / 0.58). The sheet's start is where it is won:
    the harmonics no longer take up the roller's creep while it speeds up."""
    on = _inertia_point(controller, force, speed, True)
    off = _inertia_point(controller, force, speed, False)
    assert on[0] <= 0.3 and on[1] <= 0.5, on
    assert off[1] > 0.5, off


def _point_02(estimator_params: tuple = (), controller_params: tuple = ()) -> tuple[float, float]:
    from mts_core.experiment import Experiment, run_experiment

    m = run_experiment(
        Experiment(controller="fuzzy4", profile="testbed", estimator="fused", normal_force=0.2, target=0.06,
                   estimator_params=estimator_params, controller_params=BEFORE_FORCE + controller_params)
    )  # fmt: skip
    return float(m["true_steady_rms_pct"]), float(m["true_whole_rms_pct"])


def test_at_0_2_n_the_driving_shafts_harmonic_and_the_faster_run_out_learning_win_the_point() -> None:
    """0.2 N / 60 mm/s, seed 0, fuzzy4 on the fused estimate with its defaults before the force's
    feed-forward (BEFORE_FORCE): the adjuster
    makes the force ripple +-19 % once per turn of each roller, and the driven roller's creep
    (10 % there) with it, so its encoder carries a ripple in the driving shaft's angle. With
    that harmonic learned and the run-out feed-forward at its default step (0.2 per radian)
    the point meets the bars (0.17 / 0.31 % when this test was written); without the harmonic
    the steady window misses (0.48 / 0.45 %), and at the old step (0.03) the whole sheet does
    (0.24 / 0.65 %): each mechanism is needed."""
    steady, whole = _point_02()
    assert steady <= 0.3 and whole <= 0.5, (steady, whole)
    no_harmonic = _point_02(estimator_params=(("learn_driving_runout", False),))
    assert no_harmonic[0] > 0.3, no_harmonic
    slow = _point_02(controller_params=(("runout_gain", 0.03),))
    assert slow[1] > 0.5, slow


def test_a_rate_no_shaft_turns_at_is_left_out_of_the_inertia() -> None:
    """One encoder sample whose rate is a counter's glitch (1e6 rad/s): in the inertia's term,
    as its square, it would swamp the fit (measured without the guard: b's standard deviation
    1e-17, the estimate 5000 m/s off). The edges around it are not fitted, and counted, and
    the acceleration leaves it out: b, its uncertainty and the estimate stay about those of
    the run without it. (Fitting those edges with the term left out, a regressor of 0, told b
    from the offset on no evidence: its standard deviation fell from 4.2e-6 to 2e-7.)"""
    clean, _, v_clean, _ = _run(speed=0.12, seconds=2.0)
    hit, _, v_hit, _ = _run(speed=0.12, seconds=2.0, glitch=(600, 1e6))
    f, g = hit.fit, clean.fit
    assert hit.counts["fit_rate_glitch"] == 2 and "fit_rate_glitch" not in clean.counts
    assert math.sqrt(f.P[f.I_, f.I_]) == pytest.approx(math.sqrt(g.P[g.I_, g.I_]), rel=0.05)
    assert f.inertia_coefficient == pytest.approx(g.inertia_coefficient, abs=0.2 * math.sqrt(g.P[g.I_, g.I_]))
    assert float(np.max(np.abs(v_hit - v_clean))) < 1e-3 * 0.12


def test_a_missing_or_jumping_driving_angle_leaves_its_harmonic_out_and_is_counted() -> None:
    """The driving shaft's angle: a nan in the rate window costs only its own sample (the
    rate is over the known angles), a jump faster than any shaft turns (a counter reset) is
    not used, is counted, and forgets the harmonic learned in the old angle."""
    est = make_estimator(EstimatorConfig(table=_table()), "fused")
    assert isinstance(est, FusedEstimator)
    for k in range(40):
        t = k * T
        est.on_encoder(t, 6.0 * t, 6.0, math.nan if k == 20 else 6.5 * t)
        if k == 25:
            rate, rate1 = est._shaft_rate()
            assert rate == pytest.approx(6.0) and rate1 == pytest.approx(6.5)
    est.fit.x[est.fit.U_] = 50e-6
    est.on_encoder(40 * T, 6.0 * 40 * T, 6.0, 0.0)  # from 0.51 rad to 0 in 2 ms
    assert est.counts["driving_angle_jump"] == 1
    assert est.fit.other_harmonics() == (0.0, 0.0)
    assert math.isnan(est._enc[-1][3])
    est.on_encoder(41 * T, 6.0 * 41 * T, 6.0, 0.013)  # the new angle's steps are angles again
    assert est.counts["driving_angle_jump"] == 1 and est._enc[-1][3] == 0.013
