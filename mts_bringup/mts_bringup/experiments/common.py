"""What every experiment does: start the graph recorded, feed a sheet, wait, stop, analyse.

In simulation a run is a lockstep graph run (deterministic, faster than real time): the
plant feeds one sheet and the run ends once the sheet's trailing edge has left the nip and
the sheet has coasted clear of the line sensors. On the rig (``rig=True``) the operator
feeds the sheet; the run ends when the line sensors have lost the sheet.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mts_bringup.errors import RunFailed
from mts_bringup.graph import load_graph
from mts_bringup.isolation import Domain, DomainError, choose
from mts_bringup.runner import Runner

SHEET_LENGTH = 0.294  # m, paper section 2.2
# s of wall time after which a run stops wherever it has got to: the safety net against a graph
# that stalls or a sheet the operator never feeds, not a limit a run is meant to reach
WALL_TIMEOUT = 180.0


def preload(modules: tuple[str, ...], plotting: bool = False) -> threading.Thread:
    """Import ``modules`` (and matplotlib on its Agg backend, with ``plotting``) on a daemon
    thread: a verb's later work (the analysis, the figures) is imported while the graph
    runs, which is other processes' work, instead of after the last sample. Not while the
    graph starts: preloaded then, 3 demos' graphs took 4.7-5.0 s to come up instead of 1.5
    (measured; the cause is not pinned down: the start is CPU-bound on both cores). A
    later import of the same module waits for this one (Python's import lock) and an error
    here is raised again there, so nothing is lost if it fails."""

    def load() -> None:
        import importlib

        try:
            if plotting:
                import matplotlib

                matplotlib.use("Agg")
                import matplotlib.pyplot  # noqa: F401
            for name in modules:
                importlib.import_module(name)
        except Exception:  # the verb's own import meets it again, in its own words
            pass

    thread = threading.Thread(target=load, name="mts-preload", daemon=True)
    thread.start()
    return thread


@contextmanager
def verb_domain(verb: str, rig: bool, out: Path) -> Iterator[Domain]:
    """The graph every run of a verb goes on (isolation.choose), held while the verb runs,
    announced on the terminal and stored as ``out/ros_env`` so a user can join it."""
    try:
        domain = choose(simulated=not rig)
    except DomainError as e:
        raise RunFailed(str(e)) from None
    try:
        print(f"mts {verb}: graph on {domain.describe()}; to join it: source {domain.write(out)}")
        yield domain
    finally:
        domain.release()


class Progress:
    """Progress of a run: a tqdm bar on a terminal (rate, elapsed and ETA), plain lines at
    each 10 % when not a terminal (a log or a pipe keeps one line per step, no carriage
    returns)."""

    def __init__(self, label: str, stream: IO[str] | None = None, width: int = 30) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last = -1
        self._bar: Any = None

    def _tqdm(self) -> Any:
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(total=100, desc=self.label, file=self.stream, ncols=min(100, 40 + self.width + 30),
                             bar_format="{desc} |{bar}| {n:3.0f}% [{elapsed}<{remaining}]{postfix}")  # fmt: skip
        return self._bar

    def update(self, fraction: float, note: str = "") -> None:
        f = min(1.0, max(0.0, fraction))
        pct = int(100 * f)
        if self.tty:
            bar = self._tqdm()
            bar.n = 100.0 * f
            bar.set_postfix_str(note, refresh=False)
            bar.refresh()
        elif pct // 10 != self._last // 10:
            self.stream.write(f"{self.label}: {pct}% {note}\n")
            self.stream.flush()
        self._last = pct

    def done(self, note: str = "done") -> None:
        if self.tty:
            self.update(1.0, note)
            self._tqdm().close()
        else:
            self.stream.write(f"{self.label}: {note}\n")


@dataclass
class RunResult:
    bag: Path
    sim_time_s: float
    wall_time_s: float
    completed: bool
    # s of wall time in each phase (issue 29): "start" (the graph started: processes,
    # discovery, the recorder listening), "first_sample" (from there to the first simulated
    # sample), "run" (the sheet fed until the run's end), "stop" (its end to every process
    # stopped and the bag closed)
    phases: dict[str, float] = field(default_factory=dict)


class _Watch:
    """Follows the sheet from the runner's node: the plant's sim/truth in simulation, the
    estimator's sheet/state on the rig (where there is no truth to read)."""

    def __init__(self, runner: Runner, rig: bool) -> None:
        self.lock = threading.Lock()
        self.sim_time = 0.0
        self.position = -math.inf
        self.seen_sheet = False
        self.sheet_gone_at: float | None = None
        self.last_msg_wall = time.monotonic()
        ns = f"/{runner.graph.namespace}"
        from mts_nodes.framework import SAMPLE_QOS, stamp_to_sec

        if rig:
            from mts_interfaces.msg import SheetState

            runner.node.create_subscription(
                SheetState,
                f"{ns}/sheet/state",
                lambda m: self._on_sheet(stamp_to_sec(m.header.stamp), m.position, m.sheet_present),
                SAMPLE_QOS,
            )
        else:
            from mts_interfaces.msg import PlantTruth

            runner.node.create_subscription(
                PlantTruth,
                f"{ns}/sim/truth",
                lambda m: self._on_sheet(stamp_to_sec(m.header.stamp), m.sheet_position, m.sheet_in_nip),
                SAMPLE_QOS,
            )

    def _on_sheet(self, t: float, position: float, present: bool) -> None:
        """One sample of the sheet, from either topic: when it was taken (its stamp, s), where
        the sheet is, and whether it is there (in the nip in simulation; seen by the line
        sensors on the rig). It is gone at the first sample without it after one with it, and
        back should it show again."""
        with self.lock:
            self.sim_time = t
            self.position = position
            self.last_msg_wall = time.monotonic()
            if present:
                self.seen_sheet = True
                self.sheet_gone_at = None
            elif self.seen_sheet and self.sheet_gone_at is None:
                self.sheet_gone_at = self.sim_time


def sheet_table(out: Path, seed: int) -> Path:
    """``out/line_lut.csv``: the line table of the simulated sheet of plant seed ``seed`` as a
    lab has it for its sheets, so a run never reads a sheet through another sheet's table
    (graph.yaml's is seed 0's: seed 4's sheet through it gave fuzzy4 1.03 % RMS against 0.38 %
    through its own). Seed 0: the shipped table (config/line_lut.csv); another seed: the same
    calibration that table came from (`mts calibrate lut --from-sim --seed N`: the plant core
    open loop at 60 mm/s, its edges through table_from_edges), which reproduces the shipped
    one to 1 nm at seed 0."""
    from mts_core.estimation.calibration import table_from_edges
    from mts_core.estimation.lut import save_lut
    from mts_core.simulation.calibration_run import simulate_run

    from mts_bringup.graph.files import config_dir

    path = out / "line_lut.csv"
    if seed == 0:
        shutil.copyfile(config_dir() / "line_lut.csv", path)
        return path
    edges, truth = simulate_run(0.06, seed)
    length = float(truth.leading[-1] - truth.leading[0])
    table = table_from_edges(edges, length, sensor=0)
    save_lut(table, path, comment=f"mts line look-up table: {table.n_lines} lines\nsource: plant core, open loop "
                                  f"at 0.06 m/s, seed {seed}, L = {length:.6f} m, sensor 0 (mts run: the sheet's own)")  # fmt: skip
    return path


@contextmanager
def started_graph(
    out: Path, graph: Any, domain: Domain | None = None, quiet: bool = True
) -> Iterator[Runner]:
    """A graph started for a run whose directory is ``out``: its ROS domain written to
    ``out/ros_env``, the nodes' output in ``out/logs`` (on the terminal unless ``quiet``);
    shut down, motor first, however the block ends. A process the run needs that ends by
    itself before or during the block (the recorder cannot write, the plant dies) is
    RunFailed saying why."""
    log_dir = out / "logs"
    sink: IO[str] = open(log_dir.with_suffix(".txt"), "w", encoding="utf-8") if quiet else sys.stdout  # noqa: SIM115
    runner = Runner(graph, out=sink, log_dir=log_dir, domain=domain)
    try:
        try:
            runner.choose_domain().write(out)
        except DomainError as e:
            raise RunFailed(str(e)) from None
        runner.start()
        if runner.failed:
            raise RunFailed("; ".join(runner.failed.values()))
        yield runner
        if runner.failed:
            raise RunFailed("; ".join(runner.failed.values()))
    finally:
        runner.shutdown()
        if quiet:
            sink.close()


def run_recorded(
    out: Path,
    arguments: Mapping[str, str],
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    rig: bool = False,
    max_sim_time: float = 12.0,
    settle_after: float = 0.3,
    progress: Progress | None = None,
    quiet: bool = True,
    sim_seconds: float | None = None,
    before_run: Callable[[Runner], None] | None = None,
    domain: Domain | None = None,
) -> RunResult:
    """Start the graph recorded to ``out/bag``, feed one sheet, stop when it has gone
    (or, with ``sim_seconds``, once that much time has been simulated: enough for a steady
    slip reading without waiting for the whole sheet). ``before_run(runner)`` runs once the
    graph is up (on the rig: the operator sets and confirms the normal force). A sheet
    not gone by ``max_sim_time`` ends the run incomplete; either way it runs ``settle_after``
    s of simulated time more (the sheet coasts clear of the line sensors), and never longer
    than WALL_TIMEOUT s of wall time.

    The graph goes on ``domain`` (else the Runner chooses: a domain of its own), written to
    ``out/ros_env``. A process the run needs that ends by itself (the recorder cannot create
    or write its bag, the plant dies) ends the run at once, motor first, with RunFailed
    saying why: nothing is then analysed from a bag this run did not finish."""
    args = dict(arguments)
    args["record"] = "true"
    args["bag"] = str(out / "bag")
    if not rig:
        args.setdefault("lockstep", "true")
        args.setdefault("run_dir", str(out))  # a tare or span of the simulated cells is the run's
    if not rig and not (overrides or {}).get("line_velocity_estimator", {}).get("lut_file"):
        # the simulated sheet read through its own table (written into the run directory)
        table = sheet_table(out, int(args.get("seed", "0")))
        overrides = {**(overrides or {})}
        overrides["line_velocity_estimator"] = {
            **overrides.get("line_velocity_estimator", {}),
            "lut_file": str(table),
        }
    graph = load_graph("rig" if rig else "sim", args, overrides)
    t_wall = time.monotonic()
    marks: dict[str, float] = {}
    completed = False
    watch: _Watch | None = None
    with started_graph(out, graph, domain, quiet) as runner:
        marks["started"] = time.monotonic()
        if before_run is not None:
            before_run(runner)
        watch = _Watch(runner, rig)
        end_position = SHEET_LENGTH  # the trailing edge leaves the nip
        done_at: list[float] = []

        def finished() -> bool:
            nonlocal completed
            assert watch is not None
            if runner.failed:
                return True
            with watch.lock:
                st, pos, seen, gone = watch.sim_time, watch.position, watch.seen_sheet, watch.sheet_gone_at
            if st > 0.0:
                marks.setdefault("first_sample", time.monotonic())
            if progress is not None:
                if sim_seconds is not None:
                    frac = st / sim_seconds
                else:
                    frac = (
                        max(0.0, pos) / end_position if not rig else (1.0 if gone else 0.5 if seen else 0.0)
                    )
                progress.update(frac, f"t = {st:5.2f} s")
            if not done_at:
                if sim_seconds is not None and st >= sim_seconds:
                    completed = seen
                    done_at.append(st)
                elif gone is not None or st >= max_sim_time:
                    completed = st < max_sim_time
                    done_at.append(st)
                return time.monotonic() - t_wall > WALL_TIMEOUT
            return st >= done_at[0] + settle_after or time.monotonic() - t_wall > WALL_TIMEOUT

        runner.run(finished)
        marks["ended"] = time.monotonic()
    marks["stopped"] = time.monotonic()
    sim_time = watch.sim_time if watch is not None else 0.0
    return RunResult(
        bag=out / "bag",
        sim_time_s=sim_time,
        wall_time_s=marks["stopped"] - t_wall,
        completed=completed,
        phases=_phases(t_wall, marks),
    )


def _phases(t0: float, marks: Mapping[str, float]) -> dict[str, float]:
    """RunResult.phases from the instants a run reached (a phase it never reached is left out)."""
    first = marks.get("first_sample", marks.get("ended"))
    out = {"start": marks["started"] - t0}
    if first is not None:
        out["first_sample"] = first - marks["started"]
        out["run"] = marks["ended"] - first
    out["stop"] = marks["stopped"] - marks.get("ended", marks["stopped"])
    return {k: round(v, 3) for k, v in out.items()}


def write_timing(out: Path, t_verb: float, result: RunResult, **after: float) -> dict[str, float]:
    """``out/timing.json``: where a verb's wall time went, s: ``verb_to_graph`` (the verb's
    own start-up before the graph starts: imports, the plant file, the domain), the run's
    phases, then ``after`` (analysis, figures), and ``total`` from ``t_verb`` (the verb's
    start, time.monotonic()) to now. `mts bench graph_run` reads it."""
    before = time.monotonic() - t_verb - result.wall_time_s - sum(after.values())
    timing = {
        "verb_to_graph": round(before, 3),
        **result.phases,
        **{k: round(v, 3) for k, v in after.items()},
    }
    timing["total"] = round(time.monotonic() - t_verb, 3)
    write_json(out / "timing.json", timing)
    return timing


def write_json(path: Path, data: Mapping[str, Any]) -> None:
    path.write_text(json.dumps(dict(data), indent=2, sort_keys=False) + "\n", encoding="utf-8")
