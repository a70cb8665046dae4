"""The Runner: a graph's processes started in order, its lifecycle nodes brought up, the
lockstep plant released, dead processes respawned by their policy, and the ordered stop
(motor first, recorder last)."""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from mts_nodes.framework import STATE_DIR_ENV

from mts_bringup.graph.model import Graph
from mts_bringup.isolation import Domain, choose, dds_profile_env
from mts_bringup.runner.lifecycle import (
    TRANSITION_ACTIVATE,
    TRANSITION_CONFIGURE,
    TRANSITION_DEACTIVATE,
    LifecycleClient,
)
from mts_bringup.runner.process import PARAMETERS_REFUSED, Proc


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
        self.release_wait: float | None = None  # s release_plant waited for the graph to settle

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
        self._env.update(dds_profile_env())  # config/fastdds.xml: a stop waits 0.1 s for its acks, not 3
        # this launch's own state, which outlives a process it respawns (the drive's e-stop
        # latch and its running mark: stepper_driver's latch_file) and no later launch sees
        self._env[STATE_DIR_ENV] = self._tmp.name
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
        self.lifecycle = LifecycleClient(self.node, self.spin_once)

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

    def bring_up(self, proc: Proc) -> None:
        """Configure and activate the process's lifecycle nodes."""
        proc.active = set()
        for node in proc.spec.lifecycle_nodes:
            for transition, label in ((TRANSITION_CONFIGURE, "configure"), (TRANSITION_ACTIVATE, "activate")):
                if not self.lifecycle.change_state(proc, node, transition, self.lifecycle_timeout):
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
        t0 = time.monotonic()
        end = t0 + timeout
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
            self.release_wait = time.monotonic() - t0
            self.say(
                f"plant released after {self.release_wait:.2f} s: {result.message if result else 'no answer'}"
            )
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
                    if self.lifecycle.change_state(proc, node, TRANSITION_DEACTIVATE, 2.0):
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
