"""``mts launch sim|rig|replay``: the pip-only stand-in for ``ros2 launch``.

Each node of the graph (config/graph.yaml, the same definition the launch files read) runs in
its own process with the same parameters and remaps, or, composed (launch argument compose;
the default in lockstep), with the other nodes of its container in one process; output lines
are prefixed with the process's name; lifecycle drivers are configured and activated; a
process that dies is restarted when its respawn policy says so. Ctrl-C or SIGTERM stops the
motor first (the stepper driver is deactivated, then stopped), then the other nodes in
reverse start order, and the recorder last so the bag is closed cleanly and holds the
shutdown.
"""

from __future__ import annotations

import argparse
import collections
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

from mts_bringup.ament import NotFound, executable
from mts_bringup.graph import (
    Graph,
    GraphError,
    NodeSpec,
    ProcessSpec,
    argument_defaults,
    load_graph,
    parse_param_override,
    read_params_file,
)
from mts_bringup.isolation import Domain, DomainError, choose, parse_domain

PARAMETERS_REFUSED = 2  # a node's exit status when it refuses its parameters at start-up
TRANSITION_CONFIGURE = 1
TRANSITION_ACTIVATE = 3
TRANSITION_DEACTIVATE = 4
# lifecycle_msgs/State ids each transition ends in
GOAL_STATE = {TRANSITION_CONFIGURE: 2, TRANSITION_ACTIVATE: 3, TRANSITION_DEACTIVATE: 2}
TRANSITION_STATES = (
    10  # lifecycle_msgs/State ids >= 10: configuring, cleaningup, shuttingdown, activating, ...
)


class Proc:
    """One process of the graph (a node, or a container of nodes) and the thread that relays
    its output."""

    def __init__(
        self,
        spec: ProcessSpec,
        params_dir: Path,
        out: IO[str],
        log_dir: Path | None,
        env: dict[str, str] | None = None,
    ) -> None:
        self.spec = spec
        self.env = env if env is not None else {}  # the graph's domain settings
        self.tail: collections.deque[str] = collections.deque(maxlen=40)  # its last output lines
        self.params_file = params_dir / f"{spec.name}.yaml"
        self.out = out
        self.log_dir = log_dir
        self.popen: subprocess.Popen[bytes] | None = None
        self.restarts = 0
        self.stopping = False
        self.active: set[str] = set()  # lifecycle nodes configured and activated by the runner
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def start(self) -> None:
        self.params_file.write_text(self.spec.params_yaml(), encoding="utf-8")
        exe = executable(self.spec.package, self.spec.executable)
        cmd = [
            sys.executable,
            str(exe),
            *self.spec.executable_args(),
            *self.spec.ros_args(str(self.params_file)),
        ]
        env = dict(os.environ)
        env.update(self.env)
        env.update(self.spec.environment())
        env["PYTHONUNBUFFERED"] = "1"
        # lines are prefixed with the process name; a container's also name their node
        fmt = "[{severity}] [{name}] {message}" if self.spec.container else "[{severity}] {message}"
        env.setdefault("RCUTILS_CONSOLE_OUTPUT_FORMAT", fmt)
        self.popen = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )
        self._thread = threading.Thread(target=self._relay, args=(self.popen,), daemon=True)
        self._thread.start()

    def _relay(self, popen: subprocess.Popen[bytes]) -> None:
        assert popen.stdout is not None
        log = open(self.log_dir / f"{self.spec.name}.log", "ab") if self.log_dir else None
        prefix = f"[{self.spec.name}] "
        for raw in iter(popen.stdout.readline, b""):
            if log:
                try:
                    log.write(raw)
                    log.flush()
                except OSError:  # disk full: keep relaying (a blocked pipe would stall the node)
                    log = None
            line = raw.decode("utf-8", "replace").rstrip("\n")
            self.tail.append(line)
            with self._lock:
                try:
                    self.out.write(prefix + line + "\n")
                    self.out.flush()
                except (ValueError, OSError):
                    pass
        if log:
            try:
                log.close()
            except OSError:
                pass

    def last_error(self) -> str:
        """The process's last output line that reports an error (else its last line)."""
        if self._thread is not None and self.popen is not None and self.popen.poll() is not None:
            self._thread.join(timeout=1.0)  # the relay has read everything the process wrote
        lines = [line for line in self.tail if line.strip()]
        errors = [line for line in lines if "error" in line.lower() or "fatal" in line.lower()]
        return (errors or lines or [""])[-1].strip()

    @property
    def pid(self) -> int | None:
        return self.popen.pid if self.popen else None

    def alive(self) -> bool:
        return self.popen is not None and self.popen.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            assert self.popen is not None
            try:
                self.popen.send_signal(sig)
            except ProcessLookupError:
                pass

    def wait(self, timeout: float) -> int | None:
        if self.popen is None:
            return None
        try:
            rc = self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            rc = self.popen.wait()
        if self._thread:
            self._thread.join(timeout=2.0)
        return rc


class Runner:
    """Starts a graph's processes, keeps them alive, and stops them in a safe order.

    Usable as a context manager by the experiment runners; ``node`` is the runner's own rclpy
    node (for lifecycle calls, and for experiments that want to watch topics).

    The graph goes on ``domain`` when given; else, when the caller has initialised rclpy, on
    the caller's domain (so it can watch); else on a domain chosen by
    :func:`mts_bringup.isolation.choose` (``requested_domain``, the environment, or one of
    its own), held until ``shutdown``.
    """

    def __init__(
        self,
        graph: Graph,
        out: IO[str] | None = None,
        log_dir: Path | None = None,
        lifecycle_timeout: float = 60.0,
        domain: Domain | None = None,
        requested_domain: int | None = None,
    ) -> None:
        self.graph = graph
        self.domain = domain
        self._requested_domain = requested_domain
        self._owns_domain = False
        self.out = out or sys.stdout
        self.log_dir = log_dir
        if log_dir:
            log_dir.mkdir(parents=True, exist_ok=True)
        self._tmp = tempfile.TemporaryDirectory(prefix="mts-launch-")
        self._env: dict[str, str] = {}
        self.procs = [
            Proc(spec, Path(self._tmp.name), self.out, log_dir, self._env) for spec in graph.processes
        ]
        self.lifecycle_timeout = lifecycle_timeout
        self.node: Any = None
        self._executor: Any = None
        self._rclpy_owned = False
        self.shutting_down = False
        self.exit_codes: dict[str, int | None] = {}
        # what the graph cannot do its job without: a process with no respawn that ended
        # by itself (the recorder, the plant), a lifecycle node that did not come up;
        # name -> what happened
        self.failed: dict[str, str] = {}
        self.refused: dict[str, str] = {}  # name -> why, the nodes that refused their parameters
        self._pending_bringup: list[Proc] = []

    # --- output ------------------------------------------------------------------------
    def say(self, text: str) -> None:
        try:
            self.out.write(f"[mts launch] {text}\n")
            self.out.flush()
        except ValueError:
            pass

    # --- rclpy side ----------------------------------------------------------------------
    def choose_domain(self) -> Domain:
        """The graph's domain (chosen once; raises DomainError when none can be had)."""
        if self.domain is None:
            import rclpy

            if rclpy.ok() and self._requested_domain is None:
                ctx = rclpy.get_default_context()
                localhost = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "") == "LOCALHOST"
                self.domain = Domain(ctx.get_domain_id(), localhost, "the caller's rclpy context")
            else:
                self.domain = choose(self.graph.profile != "rig", self._requested_domain)
                self._owns_domain = True
        self._env.clear()
        self._env.update(self.domain.env())
        return self.domain

    def _init_rclpy(self) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        domain = self.choose_domain()
        self.say(f"graph on {domain.describe()}")
        if not rclpy.ok():
            # the discovery range is read from the environment when the context starts
            saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
            os.environ.update(domain.env())
            try:
                rclpy.init(
                    args=["--ros-args", "-p", "use_sim_time:=false"],
                    signal_handler_options=SignalHandlerOptions.NO,
                    domain_id=domain.domain_id,
                )
            finally:
                os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
                if saved is not None:
                    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved
            self._rclpy_owned = True
        self.node = rclpy.create_node("mts_launch", namespace=f"/{self.graph.namespace}")
        # one executor for the runner's whole life: rclpy.spin_once(node) would build a
        # global wait-set executor around the node on every call, which costs a lockstep
        # graph watched by an experiment a third of a millisecond per sample
        from mts_nodes.framework import default_executor

        self._executor = default_executor()
        self._executor.add_node(self.node)
        # every node publishes a first status once it spins (mts_nodes.framework.Diagnostics):
        # the runner's evidence that a node is fully constructed
        from diagnostic_msgs.msg import DiagnosticArray

        self.nodes_up: set[str] = set()
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            self.nodes_up.add(status.name.rsplit("/", 1)[-1])

    def spin_once(self, timeout: float = 0.05) -> None:
        import rclpy

        if self.node is not None and rclpy.ok():
            self._executor.spin_once(timeout_sec=timeout)
        else:
            time.sleep(timeout)

    def proc_of(self, node_name: str) -> Proc:
        """The process that runs a node (its own, or its container)."""
        for proc in self.procs:
            if any(n.name == node_name for n in proc.spec.nodes):
                return proc
        raise KeyError(f"no node {node_name!r} in this graph")

    def _call(self, srv_type: Any, name: str, request: Any, timeout: float, proc: Proc) -> Any:
        """One service call with a fresh client; None when nothing answered in time."""
        client = self.node.create_client(srv_type, name)
        try:
            end = time.monotonic() + timeout
            while not client.wait_for_service(timeout_sec=0.05):
                if time.monotonic() > end or not proc.alive():
                    return None
            future = client.call_async(request)
            while not future.done():
                if time.monotonic() > end or not proc.alive():
                    return None
                self.spin_once(0.02)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def change_state(self, proc: Proc, node: NodeSpec, transition: int, timeout: float) -> bool:
        """Ask a lifecycle node for a transition. A request nobody answers is not simply sent
        again (a node that is still starting holds it and would then get it twice): the
        runner asks for the node's state instead. The goal state means done; the old state,
        from a node that answers, means the request was lost (after a respawn the dead
        process's service stays discovered until its lease expires, and a request sent
        before the new server is matched goes nowhere), and only then is it sent again."""
        from lifecycle_msgs.srv import ChangeState, GetState

        end = time.monotonic() + timeout
        req = ChangeState.Request()
        req.transition.id = transition
        change, get = f"{node.fqn}/change_state", f"{node.fqn}/get_state"

        def state_now() -> int | None:
            st = self._call(GetState, get, GetState.Request(), min(2.0, end - time.monotonic()), proc)
            return None if st is None else int(st.current_state.id)

        while time.monotonic() < end and proc.alive():
            result = self._call(ChangeState, change, req, min(2.0, end - time.monotonic()), proc)
            if result is not None:
                # refused: a request answered late (its reply lost) may already have done it
                return bool(result.success) or state_now() == GOAL_STATE[transition]
            while time.monotonic() < end and proc.alive():
                state = state_now()
                if state is None:
                    continue  # not spinning yet: our request waits in it
                if state == GOAL_STATE[transition]:
                    return True
                if state >= TRANSITION_STATES:
                    time.sleep(0.05)  # configuring/activating...: our request is being carried out
                    continue
                break  # it answers, and never saw our request: send it again
        return False

    def bring_up(self, proc: Proc) -> None:
        """Configure and activate the process's lifecycle nodes."""
        proc.active = set()
        for node in proc.spec.lifecycle_nodes:
            for transition, label in ((TRANSITION_CONFIGURE, "configure"), (TRANSITION_ACTIVATE, "activate")):
                if not self.change_state(proc, node, transition, self.lifecycle_timeout):
                    why = (
                        "its process exited"
                        if not proc.alive()
                        else f"no answer within {self.lifecycle_timeout:g} s"
                    )
                    self.say(f"{node.name}: lifecycle {label} failed ({why})")
                    self.failed.setdefault(node.name, f"{node.name}: lifecycle {label} failed ({why})")
                    break
            else:
                proc.active.add(node.name)
                self.say(f"{node.name}: configured and active")

    # --- life cycle of the graph -------------------------------------------------------
    def start(self) -> None:
        self._init_rclpy()
        for proc in self.procs:
            proc.start()
            hosted = f", hosting {', '.join(n.name for n in proc.spec.nodes)}" if proc.spec.container else ""
            self.say(f"started {proc.spec.name} (pid {proc.pid}{hosted})")
        for proc in self.procs:
            if proc.spec.lifecycle_nodes:
                self.bring_up(proc)
        self.release_plant()

    def release_plant(self, timeout: float = 15.0, settle: float = 0.3) -> None:
        """Lockstep: let the plant take its first step only once the graph is wired: every
        node has published its first status (it is constructed and spinning; a controller
        compiling its rule base is not), every topic has the recorder subscribed (when one
        runs), and the set of subscriptions has
        not changed for ``settle`` s (DDS matching follows discovery within milliseconds on
        one host; a command published before its subscriber is matched would be lost and
        stall the first step). So a run is deterministic and its bag holds it from t = 0."""
        held = [p for p in self.procs if p.spec.holds_plant]
        if not held:
            return
        from std_srvs.srv import Trigger

        ns = f"/{self.graph.namespace}"
        recorders = [n.name for p in self.procs for n in p.spec.nodes if n.recorder]
        # a recorder subscribes from its polled-readers companion node: count those as its own
        from mts_nodes.framework import READERS, companion_name

        readers = {companion_name(r, READERS): r for r in recorders}
        end = time.monotonic() + timeout
        stable_since = time.monotonic()
        last: set[tuple[str, str]] = set()
        while True:
            self.spin_once(0.05)
            self.poll()
            if self.failed:
                return  # the run has failed: nothing to release
            missing = []
            endpoints: set[tuple[str, str]] = set()
            for topic, _types in self.node.get_topic_names_and_types():
                if not (topic.startswith(ns + "/") or topic == "/clock"):
                    continue
                subs = {
                    readers.get(i.node_name, i.node_name)
                    for i in self.node.get_subscriptions_info_by_topic(topic)
                }
                endpoints |= {(topic, n) for n in subs}
                if not recorders:
                    continue
                pubs = [i.node_name for i in self.node.get_publishers_info_by_topic(topic)]
                if [n for n in pubs if n not in recorders and n != "mts_launch"] and not subs.intersection(
                    recorders
                ):
                    missing.append(topic)
            not_up = [n.name for p in self.procs for n in p.spec.nodes if n.name not in self.nodes_up]
            if endpoints != last or missing or not_up:
                last = endpoints
                stable_since = time.monotonic()
            elif time.monotonic() - stable_since >= settle:
                break
            if time.monotonic() > end:
                self.say(
                    f"graph not settled within {timeout} s (recorder missing {missing}): starting anyway"
                )
                break
        client = self.node.create_client(Trigger, f"{ns}/sim/start")
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                self.say("sim/start service not available: the plant stays held")
                return
            future = client.call_async(Trigger.Request())
            while not future.done():
                self.spin_once(0.02)
            result = future.result()
            self.say(f"plant released: {result.message if result else 'no answer'}")
        finally:
            self.node.destroy_client(client)

    def poll(self) -> None:
        """Respawn dead nodes whose policy says so; note the others."""
        for proc in self.procs:
            if proc.popen is None or proc.alive() or proc.stopping or self.shutting_down:
                continue
            rc = proc.popen.returncode
            if rc == PARAMETERS_REFUSED:
                # a node refuses its parameters at start-up with exit 2 (common.run_nodes): a
                # respawn would be refused the same way, forever
                reason = proc.last_error()
                why = f": {reason}" if reason else ""
                self.say(f"{proc.spec.name} exited with 2 at start-up (refused; no respawn){why}")
                proc.stopping = True
                self.exit_codes[proc.spec.name] = rc
                self.refused[proc.spec.name] = reason or "exit 2"
                self.failed[proc.spec.name] = f"{proc.spec.name} exited with {rc}{why}"
                continue
            if proc.spec.respawn:
                self.say(f"{proc.spec.name} exited with {rc}; respawning in {proc.spec.respawn_delay:.1f} s")
                proc.popen = None
                threading.Timer(proc.spec.respawn_delay, self._respawn, args=(proc,)).start()
            else:
                reason = proc.last_error()
                self.say(
                    f"{proc.spec.name} exited with {rc} (no respawn)" + (f": {reason}" if reason else "")
                )
                proc.stopping = True
                self.exit_codes[proc.spec.name] = rc
                self.failed[proc.spec.name] = f"{proc.spec.name} exited with {rc}" + (
                    f": {reason}" if reason else ""
                )

    def _respawn(self, proc: Proc) -> None:
        if self.shutting_down:
            return
        proc.restarts += 1
        proc.start()
        self.say(f"restarted {proc.spec.name} (pid {proc.pid}, restart {proc.restarts})")
        if proc.spec.lifecycle_nodes:
            self._pending_bringup.append(proc)

    def run(self, until: Callable[[], bool], period: float = 0.05) -> None:
        """Spin and supervise until ``until()`` is true."""
        while not until():
            self.spin_once(period)
            self.poll()
            while self._pending_bringup:
                self.bring_up(self._pending_bringup.pop(0))

    def shutdown(self, timeout: float = 10.0) -> dict[str, int | None]:
        """Motor first, then the rest in reverse start order, the recorder last."""
        if self.shutting_down:
            return self.exit_codes
        self.shutting_down = True
        motors = [p for p in self.procs if p.spec.motor]
        recorders = [p for p in self.procs if p.spec.recorder]
        others = [p for p in reversed(self.procs) if p not in motors and p not in recorders]
        stopped_first: list[Proc] = []
        for proc in motors:
            # deactivate only what was brought up: a driver whose configure failed has no
            # active output, and a deactivate request in that state makes rclpy raise in it
            off = 0
            for node in proc.spec.motor_nodes:
                if proc.alive() and node.lifecycle and node.name in proc.active and self.node is not None:
                    if self.change_state(proc, node, TRANSITION_DEACTIVATE, 2.0):
                        self.say(f"{node.name}: deactivated (motor stopped)")
                        off += 1
            if off == len(proc.spec.motor_nodes):
                stopped_first.append(proc)  # its output is off: it may exit with the rest
                continue
            self._stop(proc, timeout)  # no lifecycle answer: stop the process before anything else
        for group in (stopped_first + others, recorders):
            for proc in group:
                proc.stopping = True
                proc.signal(signal.SIGINT)
            for proc in group:
                self._stop(proc, timeout, signalled=True)
        if self.node is not None:
            self._executor.remove_node(self.node)
            self.node.destroy_node()
            self.node = None
            self._executor = None
        if self._rclpy_owned:
            import rclpy

            rclpy.try_shutdown()
        if self._owns_domain and self.domain is not None:
            self.domain.release()
        self._tmp.cleanup()
        return self.exit_codes

    def _stop(self, proc: Proc, timeout: float, signalled: bool = False) -> None:
        proc.stopping = True
        if proc.popen is None:
            return
        if not signalled:
            # once: a second SIGINT could land while the interpreter is finalizing, when
            # Python has put the default handler back, and kill a process stopping cleanly
            proc.signal(signal.SIGINT)
        rc = proc.wait(timeout)
        self.exit_codes[proc.spec.name] = rc
        self.say(f"stopped {proc.spec.name} (exit {rc})")

    def __enter__(self) -> Runner:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()


def build_graph_from_cli(
    profile: str, arg_items: Sequence[str], param_items: Sequence[str], params_files: Sequence[str]
) -> Graph:
    arguments: dict[str, str] = {}
    for item in arg_items:
        if ":=" not in item and "=" not in item:
            raise GraphError(f"launch argument {item!r}: expected NAME:=VALUE")
        k, v = item.split(":=", 1) if ":=" in item else item.split("=", 1)
        arguments[k.strip()] = v.strip()
    overrides: dict[str, dict[str, Any]] = {}
    for f in params_files:
        for node, params in read_params_file(Path(f)).items():
            overrides.setdefault(node, {}).update(params)
    for item in param_items:
        node, param, value = parse_param_override(item)
        overrides.setdefault(node, {})[param] = value
    return load_graph(profile, arguments, overrides)


def main(argv: list[str]) -> int:
    args_help = "\n".join(f"  {k} (default {d!r}): {desc}" for k, (d, desc) in argument_defaults().items())
    parser = argparse.ArgumentParser(
        prog="mts launch",
        description=__doc__,
        epilog="launch arguments (NAME:=VALUE):\n" + args_help,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("profile", choices=["sim", "rig", "replay"], help="which graph to start")
    parser.add_argument(
        "arguments", nargs="*", metavar="NAME:=VALUE", help="launch arguments, e.g. controller:=pi"
    )
    parser.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NODE.PARAM:=VALUE",
        help="override one node parameter (SI units), e.g. -p sim_plant.normal_force:=0.3",
    )
    parser.add_argument(
        "--params-file",
        action="append",
        default=[],
        metavar="FILE",
        help="a ROS 2 parameter YAML file (node: {ros__parameters: ...}); applied before -p",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=0.0,
        metavar="S",
        help="stop by itself after S wall-clock seconds (0 = until Ctrl-C)",
    )
    parser.add_argument(
        "--log-dir", type=Path, default=None, help="also write each node's output to DIR/<node>.log"
    )
    parser.add_argument(
        "--domain",
        default=None,
        metavar="N",
        help="ROS domain id to run the graph on (to join another graph); default: ROS_DOMAIN_ID when "
        "set, else (sim, replay) a free domain of its own, localhost only; rig: the network settings",
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="print the processes and their parameters, start nothing"
    )
    ns = parser.parse_args(argv)
    try:
        domain_id = parse_domain(ns.domain, "--domain") if ns.domain is not None else None
        graph = build_graph_from_cli(ns.profile, ns.arguments, ns.param, ns.params_file)
        for proc in graph.processes:
            executable(proc.package, proc.executable)
    except (GraphError, NotFound, DomainError) as e:
        print(f"mts launch: {e}", file=sys.stderr)
        return 2
    if ns.dry_run:
        for proc in graph.processes:
            where = f"/{proc.namespace}/{proc.name} (container)" if proc.container else proc.nodes[0].fqn
            sched = f" (SCHED_FIFO {proc.sched_priority})" if proc.sched_priority else ""
            print(
                f"{where}{sched}: {proc.package}/{proc.executable} "
                f"{' '.join([*proc.executable_args(), *proc.ros_args()])}"
            )
        return 0

    stop = threading.Event()

    def on_signal(signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    runner = Runner(graph, log_dir=ns.log_dir, requested_domain=domain_id)
    deadline = time.monotonic() + ns.duration if ns.duration > 0 else None
    try:
        try:
            domain = runner.choose_domain()
        except DomainError as e:
            print(f"mts launch: {e}", file=sys.stderr)
            return 1
        join = " ".join(f"{k}={v}" for k, v in domain.env().items())
        if ns.log_dir is not None:
            join = f"source {domain.write(ns.log_dir)}"
        runner.say(f"to join this graph ({domain.describe()}): {join}")
        runner.start()
        runner.say(
            f"{graph.profile} graph up: {len(graph.nodes)} nodes in {len(graph.processes)} processes "
            f"under /{graph.namespace}; Ctrl-C stops"
        )
        runner.run(
            lambda: (
                stop.is_set()
                or bool(runner.refused)
                or (deadline is not None and time.monotonic() > deadline)
            )
        )
    finally:
        runner.say("stopping: motor first")
        codes = runner.shutdown()
    if runner.refused:
        for name, why in runner.refused.items():
            print(f"mts launch: {name} exited with 2 at start-up: {why}", file=sys.stderr)
        return 2
    bad = {k: v for k, v in codes.items() if v not in (0, None, -signal.SIGINT)}
    if bad:
        runner.say("nodes that did not exit cleanly: " + ", ".join(f"{k} ({v})" for k, v in bad.items()))
        return 1
    runner.say("all nodes stopped cleanly")
    return 0
