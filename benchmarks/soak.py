"""Soak: N minutes of real-time closed loop (sim profile, 500 Hz) with the recorder running.

Not a CI test: a script that prints figures.

* memory: RSS of every node process (/proc/<pid>/status VmRSS) after a warm-up and at the
  end, the growth and its slope (least squares over samples every 10 s), MB and MB/min;
* messages published vs recorded, exactly, over a fixed counting window: from the first
  plant status the bag holds after the warm-up to the last one before the end (the plant's
  /diagnostics carries "samples", how many it has published, and "last_sample_stamp", the
  stamp of that last one). Published in the window = the difference of the two counts;
  recorded = the messages of sim/encoders, sim/line_edges, sim/truth whose stamps fall in
  (first stamp, last stamp]. For the chain sample -> sheet/state -> command -> stepper
  output, the recorded count of each in the same stamp window per plant sample (1.0 =
  every sample answered);
* control deadline misses: consecutive recorded commands (by their stamps, the sample
  instants they answer) more than 2x the nominal period (2 ms) apart; the largest gap;
* the loop itself: the fraction of controller states within 1 % (and 5 %) of the target
  while a sheet is under the sensors (a new sheet is fed whenever the last one has left).

The graph is the rig's default real-time layout (a process per node, the loop and the
recorder under SCHED_FIFO where the OS permits) on the simulated plant.

    python benchmarks/soak.py [--minutes 10] [--controller fuzzy4] [--bag DIR] [--rate 500] [--compose]

``--rate`` sets the loop's rate (the plant's sample period; issue 29 asks 1000 Hz) and
``--compose`` runs the loop composed in one process (the lockstep default) instead.
"""

from __future__ import annotations

import argparse
import shutil
import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from mts_bringup.graph import load_graph
from mts_bringup.runner import Runner

NOMINAL = 0.002  # s, control period
PLANT_TOPICS = ("/rig/sim/encoders", "/rig/sim/line_edges", "/rig/sim/truth")


def rss_mb(pid: int | None) -> float:
    if pid is None:
        return float("nan")
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def cdr_stamp(data: bytes) -> float:
    """header.stamp of a CDR message whose first field is a std_msgs/Header."""
    sec, nsec = struct.unpack_from("<iI", data, 4)
    return sec + 1e-9 * nsec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0, help="closed-loop duration, minutes (default 10)")
    ap.add_argument("--controller", default="fuzzy4", help="fuzzy2 | fuzzy4 | pi | open_loop")
    ap.add_argument(
        "--bag", type=Path, default=None, help="bag directory (default: a temporary one, removed)"
    )
    ap.add_argument(
        "--warmup", type=float, default=20.0, help="s before the first memory sample (default 20)"
    )
    ap.add_argument("--rate", type=float, default=500.0, help="loop rate, Hz (default 500)")
    ap.add_argument("--compose", action="store_true", help="the loop composed in one process")
    ns = ap.parse_args(argv)
    global NOMINAL
    NOMINAL = 1.0 / ns.rate

    import rclpy  # noqa: F401  (the runner initialises it)
    from diagnostic_msgs.msg import DiagnosticArray  # noqa: F401
    from mts_nodes.framework import SAMPLE_QOS, stamp_to_sec
    from std_srvs.srv import Trigger

    from mts_interfaces.msg import ControllerState, SpeedCommand

    tmp = None
    bag = ns.bag
    if bag is None:
        tmp = tempfile.mkdtemp(prefix="mts-soak-")
        bag = Path(tmp) / "bag"
    log_path = bag.parent / f"{bag.name}.soak.log"
    bag.parent.mkdir(parents=True, exist_ok=True)
    graph = load_graph(
        "sim",
        {
            "lockstep": "false",
            "compose": "true" if ns.compose else "false",
            "realtime": "true",
            "sample_period": repr(NOMINAL),
            "record": "true",
            "bag": str(bag),
            "controller": ns.controller,
        },
    )
    log = open(log_path, "w", encoding="utf-8")  # noqa: SIM115
    runner = Runner(graph, out=log)
    cmd_stamps: list[float] = []
    cmd_arrival: list[float] = []
    on_target = [0, 0, 0]  # states within 1 %, within 5 %, states with a sheet
    last_fresh = [time.monotonic()]
    rss: dict[str, list[tuple[float, float]]] = {p.spec.name: [] for p in runner.procs}
    fed = 0
    t_start = time.monotonic()
    try:
        runner.start()
        node = runner.node

        def on_cmd(m: SpeedCommand) -> None:
            cmd_stamps.append(stamp_to_sec(m.header.stamp))
            cmd_arrival.append(time.monotonic())

        def on_state(m: ControllerState) -> None:
            if not m.stale_input:
                last_fresh[0] = time.monotonic()
                on_target[2] += 1
                on_target[0] += abs(m.error) <= 0.01 * m.target_speed
                on_target[1] += abs(m.error) <= 0.05 * m.target_speed

        node.create_subscription(SpeedCommand, "feed/speed_command", on_cmd, SAMPLE_QOS)
        node.create_subscription(ControllerState, "controller/state", on_state, SAMPLE_QOS)
        feed = node.create_client(Trigger, "sim/feed_sheet")
        pending = None
        end = time.monotonic() + 60.0 * ns.minutes
        next_rss = time.monotonic() + ns.warmup
        next_note = time.monotonic() + 60.0
        print(f"soak: {ns.minutes:g} min real time at {ns.rate:g} Hz ({'composed' if ns.compose else 'a process per node'}), "
              f"controller {ns.controller}, bag {bag}", flush=True)  # fmt: skip
        while time.monotonic() < end:
            slice_end = time.monotonic() + 0.1
            runner.run(lambda: time.monotonic() > slice_end, period=0.01)  # noqa: B023
            now = time.monotonic()
            if pending is None and now - last_fresh[0] > 0.5 and feed.service_is_ready():
                pending = feed.call_async(Trigger.Request())  # the last sheet has left: feed one
                fed += 1
                last_fresh[0] = now + 2.0  # give it time to reach the sensors
            elif pending is not None and pending.done():
                pending = None
            if now >= next_rss:
                for p in runner.procs:
                    rss[p.spec.name].append((now - t_start, rss_mb(p.pid)))
                next_rss = now + 10.0
            if now >= next_note:
                print(
                    f"  {(now - t_start) / 60:.1f} min: {len(cmd_stamps)} commands, {fed} sheets", flush=True
                )
                next_note = now + 60.0
        t_probe = (cmd_stamps[0], cmd_stamps[-1]) if cmd_stamps else (0.0, 0.0)
        restarts = {p.spec.name: p.restarts for p in runner.procs if p.restarts}
    finally:
        codes = runner.shutdown()
        log.close()

    # --- figures -------------------------------------------------------------------------
    from mts_core.bag.reader import decode_messages, open_bag, read_messages

    info = open_bag(bag).info()
    counts = {t.name: t.message_count for t in info.topics} if hasattr(info, "topics") else {}
    if not counts:
        counts = {}
        for topic, *_ in read_messages(bag):
            counts[topic] = counts.get(topic, 0) + 1
    # (plant samples published so far, stamp of the last one) from each recorded status
    diag: list[tuple[int, float]] = []
    for _topic, _ty, _lt, _pt, msg in decode_messages(bag, ["/diagnostics"]):
        for s in msg.status:
            if s.name == "/rig/sim_plant":
                kv = {v.key: v.value for v in s.values}
                if "samples" in kv and "last_sample_stamp" in kv:
                    diag.append((int(kv["samples"]), float(kv["last_sample_stamp"])))
    diag.sort()
    warm = [d for d in diag if d[1] >= diag[0][1] + ns.warmup] if diag else []
    chain = ("/rig/sim/line_edges", "/rig/sheet/state", "/rig/feed/speed_command", "/rig/sim/stepper")
    between: dict[str, int] = {}
    rec_cmds: list[float] = []
    # samples are >= 1 ms apart: a 0.1 ms margin puts each stamp on the right side exactly
    margin = 1e-4
    if len(warm) >= 2:
        (s0, st0), (s1, st1) = warm[0], warm[-1]
        for topic, _ty, _lt, _pt, d in read_messages(bag, [*PLANT_TOPICS, *chain]):
            stamp = cdr_stamp(d)
            if st0 + margin < stamp <= st1 + margin:
                between[topic] = between.get(topic, 0) + 1
                if topic == "/rig/feed/speed_command":
                    rec_cmds.append(stamp)
    rec_in_window = sum(1 for s in rec_cmds if t_probe[0] <= s <= t_probe[1])

    print(f"\nexit codes: {codes}; respawns: {restarts or 'none'}; sheets fed: {fed}")
    print("\nmemory (RSS, MB): node, after warm-up, at the end, growth, slope MB/min")
    for name, samples in rss.items():
        good = [(t, m) for t, m in samples if np.isfinite(m)]
        if len(good) < 2:
            print(f"  {name:24s} (not enough samples)")
            continue
        t = np.array([x[0] for x in good]) / 60.0
        m = np.array([x[1] for x in good])
        slope = float(np.polyfit(t, m, 1)[0])
        print(f"  {name:24s} {m[0]:8.1f} {m[-1]:8.1f} {m[-1] - m[0]:+8.2f} {slope:+8.3f}")

    if len(warm) >= 2:
        pub = s1 - s0
        print(
            f"\nmessages in the counting window, plant samples {s0 + 1}-{s1} "
            f"(stamps {st0:.3f}-{st1:.3f} s, {(st1 - st0) / 60:.2f} min):"
        )
        print("  topic, published (plant sample count), recorded, recorded - published")
        for topic in PLANT_TOPICS:
            rec = between.get(topic, 0)
            print(f"  {topic:28s} {pub:>10} {rec:>10} {rec - pub:>+8}")
        print("  the chain, recorded per plant sample (1.000 = every sample answered):")
        for topic in chain:
            print(f"  {topic:28s} {between.get(topic, 0):>10} {between.get(topic, 0) / max(pub, 1):>10.4f}")
    print(
        f"  commands seen by this script's own subscriber in its stamp window: {len(cmd_stamps)}, "
        f"recorded in that window: {rec_in_window}"
    )
    print(f"  whole bag: {info.message_count} messages, {counts.get('/rig/feed/speed_command', 0)} commands")

    st = np.array(sorted(rec_cmds))
    if st.size > 2:
        gaps = np.diff(st)
        misses = int(np.sum(gaps > 2 * NOMINAL))
        arr = np.diff(np.array(cmd_arrival))
        print(f"\ncontrol deadlines (recorded commands): {st.size} over {(st[-1] - st[0]) / 60:.2f} min "
              f"({st.size / max(st[-1] - st[0], 1e-9):.1f} per s, nominal {1 / NOMINAL:.0f})")  # fmt: skip
        print(f"  command period (stamps) > 2x nominal ({2 * NOMINAL * 1e3:.0f} ms): {misses} "
              f"({100.0 * misses / gaps.size:.3f} %), largest gap {gaps.max() * 1e3:.1f} ms, "
              f"p99 {np.percentile(gaps, 99) * 1e3:.2f} ms")  # fmt: skip
        print(f"  arrival period at this script's subscriber: p99 {np.percentile(arr, 99) * 1e3:.2f} ms, "
              f"max {arr.max() * 1e3:.1f} ms, > {2 * NOMINAL * 1e3:g} ms: {int(np.sum(arr > 2 * NOMINAL))}")  # fmt: skip
    # the loop, from the recorded controller states in the counting window (every one: the
    # script's own subscriber may lag on a loaded machine and see only some)
    rec_target = [0, 0, 0]
    if len(warm) >= 2:
        for _topic, _ty, _lt, _pt, m in decode_messages(bag, ["/rig/controller/state"]):
            # a decoded message (mcap_ros2): its Time has .sec and .nanosec, all stamp_to_sec reads
            stamp = stamp_to_sec(m.header.stamp)
            if st0 + margin < stamp <= st1 + margin and not m.stale_input:
                rec_target[2] += 1
                rec_target[0] += abs(m.error) <= 0.01 * m.target_speed
                rec_target[1] += abs(m.error) <= 0.05 * m.target_speed
    for label, (n1, n5, n) in (("recorded", rec_target), ("seen by this script", on_target)):
        if n:
            print(
                f"\nloop on target while a sheet is present ({label}): within 1 %: {100.0 * n1 / n:.2f} %, "
                f"within 5 %: {100.0 * n5 / n:.2f} % of {n} controller states"
            )
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        print(f"\nbag: {bag}, runner log: {log_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
