"""Benchmark of the whole simulated graph in its process layouts. By default: the rig's
default real-time layout, what `mts launch rig` starts (a process per node, the control
loop's processes and the recorder under SCHED_FIFO where the OS permits; `mts launch sim
realtime:=true` on the simulated plant), five runs and the worst;
``--layout all`` adds the control loop composed (compose:=true) and a process per node under
the normal scheduler (realtime:=false), and lockstep (``--layout lockstep`` alone: at 200 and
500 Hz, composed and a process per node, with each process's CPU per sample and the node
that takes the most). The recorder is never composed.

1. Real time, 500 Hz control, recorder running: the latency from a plant device sample
   (its header stamp, taken when the plant publishes it) to the stepper output that answers
   it (``command_stamp`` carries the sample's stamp through estimator, controller and
   driver), measured by the plant itself when the answer arrives (its loop_latency
   diagnostics, over the measured window): p50, p99, max. Goal: p99 <= 3 ms.
2. Lockstep at 200 Hz control: simulated seconds per wall second (real-time factor) of the
   full graph. Goal: >= 5x.

    python benchmarks/bench_graph.py [--seconds 10] [--runs 5] [--layout default|all|...]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from mts_bringup.graph import load_graph
from mts_bringup.runner import Runner

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.graph


def graph_cpu(runner: Runner) -> float:
    """CPU seconds used so far by every process of the graph."""
    from tests.graph import cpu_seconds

    return sum(cpu_seconds(proc.pid) for proc in runner.procs if proc.pid)


# layout name -> launch arguments (real time)
# "default": the rig's default real-time layout (what `mts launch rig` starts: a process per
# node, the loop and the recorder under SCHED_FIFO), here on the simulated plant
LAYOUTS: dict[str, dict[str, str]] = {
    "default": {"compose": "false", "realtime": "true"},
    "composed, SCHED_FIFO": {"compose": "true", "realtime": "true"},
    "processes, normal scheduler": {"compose": "false", "realtime": "false"},
}


def latency(seconds: float, record: bool, layout: dict[str, str], rate: float = 500.0) -> dict[str, float]:
    """Real time at ``rate`` Hz: the plant's own loop latency over ``seconds`` (its diagnostics:
    for each sample, the wall time from the sample's stamp to the first StepperOutput that
    answers it), and the cores the graph used meanwhile."""
    from diagnostic_msgs.msg import DiagnosticArray

    with tempfile.TemporaryDirectory() as tmp:
        args = {
            "lockstep": "false",
            "sample_period": repr(1.0 / rate),
            "record": "true" if record else "false",
            "bag": str(Path(tmp) / "bag"),
            "controller": "fuzzy4",
            **layout,
        }
        graph = load_graph("sim", args, overrides={"sim_plant": {"latency_window": seconds}})
        status: dict[str, str] = {}
        stamps: list[float] = []
        log = open(Path(tmp) / "log.txt", "w")  # noqa: SIM115
        runner = Runner(graph, out=log)
        try:
            runner.start()

            def on_diag(msg: DiagnosticArray) -> None:
                for st in msg.status:
                    if st.name.endswith("/sim_plant"):
                        status.clear()
                        status.update({kv.key: kv.value for kv in st.values})
                        stamps.append(time.monotonic())

            runner.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
            # let discovery settle and the sheet get under the sensors
            settle = time.monotonic() + 2.0
            runner.run(lambda: time.monotonic() > settle)
            c0, w0 = graph_cpu(runner), time.monotonic()
            end = w0 + seconds
            runner.run(lambda: time.monotonic() > end)
            cores = (graph_cpu(runner) - c0) / (time.monotonic() - w0)
            # the plant's next status covers the window just measured
            n = len(stamps)
            wait = time.monotonic() + 3.0
            runner.run(lambda: len(stamps) > n or time.monotonic() > wait)
        finally:
            runner.shutdown()
            log.close()
        refused = "SCHED_FIFO priority" in (Path(tmp) / "log.txt").read_text()
        fifo = [p.spec.name for p in runner.procs if p.spec.sched_priority]
    if "loop_latency_p99_ms" not in status:
        return {}
    return {
        "sched": "SCHED_FIFO refused: normal scheduler"
        if refused
        else f"SCHED_FIFO: {len(fifo)} processes"
        if fifo
        else "normal scheduler",
        "p50": float(status["loop_latency_p50_ms"]),
        "p99": float(status["loop_latency_p99_ms"]),
        "max": float(status["loop_latency_max_ms"]),
        "samples": float(status["loop_latency_samples"]),
        "cores": cores,
    }


def lockstep_rtf(seconds: float, period: float, compose: bool) -> tuple[float, dict[str, float]]:
    """Lockstep at ``period``: simulated seconds per wall second, and each process's CPU per
    simulated sample (us) over the same window (a process per node: which node bounds the
    loop; composed: the container's sum)."""
    from mts_nodes.framework import SAMPLE_QOS, stamp_to_sec
    from rosgraph_msgs.msg import Clock

    with tempfile.TemporaryDirectory() as tmp:
        args = {
            "lockstep": "true",
            "sample_period": str(period),
            "controller": "fuzzy4",
            "compose": "true" if compose else "false",
        }
        graph = load_graph("sim", args)
        log = open(Path(tmp) / "log.txt", "w")  # noqa: SIM115
        runner = Runner(graph, out=log)
        sim = [0.0]
        try:
            runner.start()

            def on_clock(msg: Clock) -> None:
                sim[0] = stamp_to_sec(msg.clock)

            runner.node.create_subscription(Clock, "/clock", on_clock, SAMPLE_QOS)
            end = time.monotonic() + 3.0
            runner.run(lambda: time.monotonic() > end or sim[0] > 0.05)
            from tests.graph import cpu_seconds

            procs = [p for p in runner.procs if p.pid]
            c0 = {p.spec.name: cpu_seconds(p.pid) for p in procs}
            s0, w0 = sim[0], time.monotonic()
            end = w0 + seconds
            runner.run(lambda: time.monotonic() > end)
            s1, w1 = sim[0], time.monotonic()
            c1 = {p.spec.name: cpu_seconds(p.pid) for p in procs}
        finally:
            runner.shutdown()
            log.close()
    samples = max((s1 - s0) / period, 1.0)
    per_sample = {name: 1e6 * (c1[name] - c0[name]) / samples for name in c0}
    return (s1 - s0) / (w1 - w0), per_sample


def describe(lat: dict[str, Any]) -> str:
    return (
        f"loop latency at the plant over {lat['samples']:.0f} samples: p50 {lat['p50']:.2f} ms, "
        f"p99 {lat['p99']:.2f} ms, max {lat['max']:.2f} ms; graph CPU {lat['cores']:.2f} cores ({lat['sched']})"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=10.0, help="measurement time of each run, s")
    p.add_argument("--runs", type=int, default=5, help="runs of the default layout (the worst is reported)")
    p.add_argument("--rate", type=float, default=500.0,
                   help="real-time loop rate, Hz (default 500; issue 29 asks 1000 with p99 <= 1 ms)")  # fmt: skip
    p.add_argument(
        "--layout",
        choices=["default", "all", "lockstep", *[k for k in LAYOUTS if k != "default"]],
        default="default",
        help="what to measure (default: the default real-time layout only)",
    )
    ns = p.parse_args()
    worst: dict[str, Any] = {}
    if ns.layout in ("default", "all"):
        for k in range(ns.runs):
            lat = latency(ns.seconds, record=True, layout=LAYOUTS["default"], rate=ns.rate)
            if not lat:
                print(f"rig default layout, run {k + 1}: the plant reported no loop latency", flush=True)
                worst = {"p99": float("inf")}
                continue
            print(
                f"rig default layout, run {k + 1}/{ns.runs}, real time {ns.rate:g} Hz, recorder on: {describe(lat)}",
                flush=True,
            )
            if not worst or lat["p99"] > worst["p99"]:
                worst = lat
        goal = 3.0 if ns.rate <= 500.0 else 1.0  # ms: 500 Hz's budget; issue 29's at 1 kHz
        print(
            f"the rig's default real-time layout at {ns.rate:g} Hz: worst p99 of {ns.runs} runs "
            f"{worst['p99']:.2f} ms (goal <= {goal:g} ms: {worst['p99'] / goal:.2f} of the budget)",
            flush=True,
        )
    others = [k for k in LAYOUTS if k != "default"] if ns.layout == "all" else []
    if ns.layout in LAYOUTS and ns.layout != "default":
        others = [ns.layout]
    for name in others:
        lat = latency(ns.seconds, record=True, layout=LAYOUTS[name], rate=ns.rate)
        print(
            f"{name}: real time {ns.rate:g} Hz, recorder on: {describe(lat) if lat else 'no loop latency'}",
            flush=True,
        )
    if ns.layout in ("all", "lockstep"):
        # 200 Hz (the goal's rate) and 500 Hz (the demo's); a process per node says which
        # node bounds the lockstep loop (the most CPU per sample), composed what it sums to
        for period in (0.005, 0.002):
            for compose in (True, False):
                rtf, cpu = lockstep_rtf(ns.seconds, period, compose=compose)
                name = "composed (the lockstep default)" if compose else "a process per node"
                each = ", ".join(f"{k} {v:.0f}" for k, v in sorted(cpu.items(), key=lambda kv: -kv[1]))
                print(f"lockstep {1.0 / period:.0f} Hz, {name}: real-time factor {rtf:.2f}x (goal >= 5x at "
                      f"200 Hz); CPU per sample, us: {each}", flush=True)  # fmt: skip
                if not compose:
                    slow = max((k for k in cpu if k != "bag_recorder"), key=lambda k: cpu[k])
                    print(f"  the slowest node: {slow}, {cpu[slow]:.0f} us of CPU a sample (the loop's "
                          f"{sum(v for k, v in cpu.items() if k != 'bag_recorder'):.0f})", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
