"""The plant's line-edge search (kernel.line_edges, compiled and interpreted) against its
reference, LineSensorModel.crossings substep by substep with the cursors and gate the step
keeps: the same edges, times and order, forward, backward and turning within a sample; the
buffer that runs short; the cursors' walk."""

from __future__ import annotations

import math
import random
from bisect import bisect_right

import numpy as np
import pytest
from mts_core.plant import kernel as K
from mts_core.plant.devices import LineSensorModel

from mts_core import lines


def reference(
    sens: LineSensorModel, u: list[float], t0: float, h: float, sensor: int
) -> list[tuple[float, int, bool]]:
    out = []
    for k in range(len(u) - 1):
        for frac, rising in sens.crossings(u[k], u[k + 1]):
            out.append((t0 + h * (k + frac), sensor, rising))
    return out


def plant_search(
    sensors: tuple[LineSensorModel, LineSensorModel], u: list[float], t0: float, h: float,
    cursors: list[int], gate: tuple[float, float],
) -> tuple[list[tuple[float, int, bool]], list[int], tuple[float, float]]:  # fmt: skip
    """What the plant's step searched before the kernel did (its Python, kept as the
    reference): per sensor that reaches its next edge (or the one behind, moving back), the
    crossings substep by substep, the cursor moved to the path's end, the gate from the
    cursors."""
    lo, hi = gate
    u_a, u_b = u[0], u[-1]
    out: list[tuple[float, int, bool]] = []
    cur = list(cursors)
    if lo <= u_b < hi:
        return out, cur, gate
    moved = False
    for idx in range(2):
        pos = sensors[idx].positions
        c = cur[idx]
        if u_b >= u_a:
            if c >= len(pos) or pos[c] > u_b:
                continue
        elif c == 0 or pos[c - 1] <= u_b:
            continue
        cur[idx] = bisect_right(pos, u_b)
        moved = True
        out += reference(sensors[idx], u, t0, h, idx)
    if moved:
        lo, hi = -math.inf, math.inf
        for idx in range(2):
            pos = sensors[idx].positions
            if cur[idx] < len(pos):
                hi = min(hi, pos[cur[idx]])
            if cur[idx] > 0:
                lo = max(lo, pos[cur[idx] - 1])
    return out, cur, (lo, hi)


BUILDS = {"reference": K.REFERENCE, "numba": K.compiled()}


@pytest.mark.parametrize("build", list(BUILDS))
@pytest.mark.parametrize("seed", range(4))
def test_the_kernels_edge_search_is_the_substep_reference(build: str, seed: int) -> None:
    """kernel.line_edges (both builds) against the substep reference along random paths forward and
    back: the same edges in the same order (sensor 0's, then 1's), times to the bit, and the
    cursors and gate after; a buffer too small changes nothing and says how many."""
    kern = BUILDS[build]
    rng = random.Random(100 + seed)
    pattern = lines.generate(seed=seed)
    sensors = (
        LineSensorModel(pattern, 0.5e-3, 0.55, 0.0),
        LineSensorModel(pattern, 0.5e-3, 0.55, 0.3e-3 * (seed + 1)),
    )
    arr = np.array([sensors[0].positions, sensors[0].starts, sensors[1].positions, sensors[1].starts])
    x0 = -5e-3
    st = K.new_state()
    found = both = back = 0
    for trial in range(300):
        n_hist = rng.randint(2, 14)
        e = sensors[rng.randrange(2)].positions[rng.randrange(len(sensors[0].positions))]
        step = rng.choice([1e-5, 1e-4, 6e-4])
        s = [e + x0 + rng.uniform(-2.0, 1.0) * step * n_hist * 0.3]
        for _ in range(n_hist - 1):
            s.append(s[-1] + rng.gauss(0.3 * step if trial % 4 else -0.3 * step, step))
        if rng.random() < 0.1:
            s[rng.randrange(1, n_hist)] = s[0]  # a substep that does not move
        if trial % 50 == 7:
            s = [s[-1]] * n_hist  # no motion at all
        hist = np.zeros(16)
        hist[:n_hist] = s
        u = [x - x0 for x in hist[:n_hist].tolist()]
        kern.line_cursors(st, arr, u[0])  # a sheet's start: cursors and gate at the path's start
        cursors = [int(st[K.S_CUR0]), int(st[K.S_CUR1])]
        assert cursors == [bisect_right(sens.positions, u[0]) for sens in sensors]
        gate = (float(st[K.S_GLO]), float(st[K.S_GHI]))
        if trial % 3 == 0:  # a gate left narrower than the cursors make (the sample before)
            gate = (gate[0], min(gate[1], u[0] + 1e-6))
            st[K.S_GHI] = gate[1]
        st[K.S_S0] = hist[0]
        want, want_cur, want_gate = plant_search(sensors, u, 2.5, 2.5e-4, cursors, gate)
        if len(want) >= 2:  # too small a buffer: nothing changes, it says how many
            before = st.copy()
            small = np.zeros(K.E_SLOTS * (len(want) - 1))
            assert kern.line_edges(st, arr, hist, n_hist, x0, 2.5, 2.5e-4, small) == -len(want)
            assert np.array_equal(st, before)
        buf = np.zeros(K.E_SLOTS * 256)
        n = kern.line_edges(st, arr, hist, n_hist, x0, 2.5, 2.5e-4, buf)
        got = [(t, int(i), r > 0.0) for t, i, r in buf[: K.E_SLOTS * n].reshape(-1, 3).tolist()]
        assert got == want
        assert [int(st[K.S_CUR0]), int(st[K.S_CUR1])] == want_cur
        assert (float(st[K.S_GLO]), float(st[K.S_GHI])) == want_gate
        found += n
        both += len({i for _, i, _ in got}) == 2
        back += u[-1] < u[0] and n > 0
    assert found > 200 and both > 20 and back > 20  # both sensors, both ways, were exercised


def test_a_sample_crossing_more_edges_than_the_buffer_holds_loses_none() -> None:
    """The plant's edge buffer grows when a sample crosses more edges than it holds (a racing
    rotor): every sample as with a buffer that never ran short, the noise stream too."""
    from mts_core.plant import Plant, load_plant_config

    runs = []
    for small in (False, True):
        plant = Plant(load_plant_config(None, {"profile": "testbed"}), seed=2)
        if small:  # a workspace with room for one edge
            plant._resize(edges=1)
            assert plant._ebuf.shape[0] == K.E_SLOTS
        plant.feed_sheet()
        rows = []
        for i in range(2500):
            rate = 3000.0 if i < 1200 else 40000.0  # 0.24 mm, then several edges a sample
            smp = plant.step(rate, True, 0.002)
            rows.append((smp.t, smp.line_edges, smp.load_cells, smp.truth.sheet_position))
        runs.append(rows)
        if small:
            assert plant._ebuf.shape[0] > K.E_SLOTS  # it grew
    assert runs[0] == runs[1]
    assert max(len(r[1]) for r in runs[0]) >= 2


def test_a_sample_of_more_substeps_than_the_workspace_holds_grows_it_and_loses_nothing() -> None:
    """A 0.3 s sample takes about 300 substeps, the workspace's history holds 64: it grows
    (state, constants, line edges and edge buffer carried over) and the sample and the next
    are those of a plant whose history never ran short."""
    from mts_core.plant import Plant, load_plant_config

    runs = []
    for roomy in (False, True):
        plant = Plant(load_plant_config(None, {"profile": "testbed"}), seed=2)
        if roomy:
            plant._resize(substeps=4096)
        plant.feed_sheet()
        rows = []
        for dt in [0.002] * 300 + [0.3] + [0.002] * 50:
            smp = plant.step(3000.0, True, dt)
            rows.append((smp.t, smp.line_edges, smp.load_cells, smp.truth.sheet_position, smp.encoder_counts))
        runs.append(rows)
        assert plant._hist.shape[0] >= 300
    assert runs[0] == runs[1]
    assert len(runs[0][300][1]) > 50  # the long sample's edges


@pytest.mark.parametrize("build", list(BUILDS))
def test_the_cursor_walk_is_bisect_right_from_anywhere(build: str) -> None:
    """kernel.walk_right (the cursors' search, by walking) and search_right give
    bisect_right's index from any start, at an edge, between, beyond both ends, for NaN."""
    kern = BUILDS[build]
    rng = random.Random(7)
    pos = sorted(rng.uniform(0.0, 0.3) for _ in range(200))
    arr = np.array([[0.0] * 200, pos])
    xs = [rng.uniform(-0.01, 0.31) for _ in range(200)] + [pos[0], pos[17], pos[-1], -1.0, 1.0, math.nan]
    for x in xs:
        want = bisect_right(pos, x)
        assert kern.search_right(arr, 1, x, 200) == want
        for c in (0, 199, 200, rng.randrange(201), max(0, want - 1), min(200, want + 1)):
            assert kern.walk_right(arr, 1, x, 200, c) == want


@pytest.mark.parametrize("build", list(BUILDS))
def test_an_edge_crossed_back_and_forth_is_reported_each_time(build: str) -> None:
    kern = BUILDS[build]
    pattern = lines.generate(seed=0)
    sens = LineSensorModel(pattern, 0.5e-3, 0.5)
    far = LineSensorModel(pattern, 0.5e-3, 0.5, 0.05)  # sensor 1, 50 mm across: elsewhere
    arr = np.array([sens.positions, sens.starts, far.positions, far.starts])
    e = sens.positions[10]
    u = [e - 1e-5, e + 1e-5, e - 1e-5, e + 2e-5]
    st = K.new_state()
    kern.line_cursors(st, arr, u[0])
    st[K.S_S0] = u[0]
    hist = np.zeros(8)
    hist[:4] = u
    buf = np.zeros(K.E_SLOTS * 16)
    n = kern.line_edges(st, arr, hist, 4, 0.0, 0.0, 1.0, buf)
    got = [(t, int(i), r > 0.0) for t, i, r in buf[: K.E_SLOTS * n].reshape(-1, 3).tolist() if i == 0]
    assert [r for _, _, r in got] == [sens.starts[10], not sens.starts[10], sens.starts[10]]
    assert got == reference(sens, u, 0.0, 1.0, 0)
