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
        release_timeout: float = 15.0,
    ) -> None:
        self.graph = graph
        self.release_timeout = release_timeout  # s a lockstep plant waits for the graph, at most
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
        # node -> (monotonic s received, namespace, its latest matching report): the lockstep
        # nodes' evidence that their endpoints have matched (framework.matching)
        self.matching: dict[str, tuple[float, str, dict[tuple[str, str], tuple[int, int]]]] = {}
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)
        self.lifecycle = LifecycleClient(self.node, self.spin_once)

    def _on_diagnostics(self, msg: Any) -> None:
        from mts_nodes.framework import matching

        now = time.monotonic()
        for status in msg.status:
            ns, _, name = status.name.rpartition("/")
            self.nodes_up.add(name)
            if self.release_wait is not None:
                continue  # released: no report is read again
            report = matching.from_values({kv.key: kv.value for kv in status.values})
            if report is None:
                self.matching.pop(name, None)  # it no longer reports (its clock has moved)
            else:
                self.matching[name] = (now, ns or "/", report)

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

    def release_plant(self, timeout: float | None = None, settle: float = 0.3) -> None:
        """Lockstep: let the plant take its first step only once the graph is wired: every
        node has published its first status (it is constructed and spinning; a controller
        compiling its rule base is not), every topic has the recorder subscribed (when one
        runs), the set of endpoints has not changed for ``settle`` s, and every node that
        reports its matching (a lockstep node, until its clock moves: framework.matching) has
        said, since the last change on its topics, that each of its publishers and
        subscriptions has matched every peer it can match, as many as its own graph view and
        this runner's show. A graph view is no evidence of matching: discovery of two other
        participants can run ahead of their matching, and a sample a writer publishes before
        it has matched its reader is lost for it (VOLATILE), which stalled the first step
        for the plant's lockstep_timeout. So a run is deterministic and its bag holds it
        from t = 0. Not so within ``timeout`` s: the runner says what was missing (which
        node, which topic) and releases the plant anyway."""
        held = [p for p in self.procs if p.spec.holds_plant]
        if not held:
            return
        from std_srvs.srv import Trigger

        if timeout is None:
            timeout = self.release_timeout
        ns = f"/{self.graph.namespace}"
        recorders = [n.name for p in self.procs for n in p.spec.nodes if n.recorder]
        # a recorder subscribes from its polled-readers companion node: count those as its own
        from mts_nodes.framework import READERS, companion_name, matching

        readers = {companion_name(r, READERS): r for r in recorders}
        t0 = time.monotonic()
        end = t0 + timeout
        stable_since = t0
        seen: dict[tuple[str, str], frozenset[tuple[Any, ...]]] = {}
        changed_at: dict[tuple[str, str], float] = {}  # (topic, kind) -> when that set last changed
        unmatched: list[str] = []
        looked = False
        while True:
            self.spin_once(0.05)
            self.poll()
            if self.failed:
                return  # the run has failed: nothing to release
            now = time.monotonic()
            missing = []
            view: dict[str, tuple[list[Any], list[Any]]] = {}
            for topic, _types in self.node.get_topic_names_and_types():
                if not matching.in_graph(topic, ns):
                    continue
                pubs = self.node.get_publishers_info_by_topic(topic)
                subs = self.node.get_subscriptions_info_by_topic(topic)
                view[topic] = (pubs, subs)
                if not recorders:
                    continue
                sub_nodes = {readers.get(i.node_name, i.node_name) for i in subs}
                if [i for i in pubs if i.node_name not in recorders and i.node_name != "mts_launch"] and (
                    not sub_nodes.intersection(recorders)
                ):
                    missing.append(topic)
            # (topic, kind) -> its endpoints (GIDs: one replaced by another is a change)
            endpoints = {
                (topic, kind): frozenset((i.node_name, tuple(i.endpoint_gid)) for i in infos)
                for topic, (pubs, subs) in view.items()
                for kind, infos in ((matching.PUB, pubs), (matching.SUB, subs))
            }
            changed = {k for k in endpoints.keys() | seen.keys() if endpoints.get(k) != seen.get(k)}
            for key in changed:
                # what is there at the first look is as old as a report can be: reports
                # older than it are checked against the counts (an endpoint added since is
                # more than they say were matched, or one they do not cover)
                changed_at[key] = now if looked else 0.0
            seen = endpoints
            looked = True
            unmatched = self._unmatched(view, changed_at)
            not_up = [n.name for p in self.procs for n in p.spec.nodes if n.name not in self.nodes_up]
            if changed or missing or not_up:
                stable_since = now
            elif now - stable_since >= settle and not unmatched:
                break
            if now > end:
                what = [f"recorder missing {missing}"]
                if not_up:
                    what.append(f"no status from {', '.join(not_up)}")
                if unmatched:
                    what.append("unmatched: " + "; ".join(unmatched))
                self.say(f"graph not settled within {timeout} s ({'; '.join(what)}): starting anyway")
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

    # a report counts once received this long after the runner saw the last change it has to
    # cover: one published before the change and still on its way is not evidence
    REPORT_MARGIN = 0.1  # s

    def _unmatched(
        self, view: dict[str, tuple[list[Any], list[Any]]], changed_at: dict[tuple[str, str], float]
    ) -> list[str]:
        """What the nodes reporting their matching have not matched yet, in words (empty:
        all of it). ``view``: topic -> (publishers, subscriptions) as this runner sees them;
        ``changed_at``: (topic, kind) -> when the runner saw that set of endpoints change.

        A node's report has to be newer than the last change of the peers of each endpoint
        it reports (a publisher's subscriptions, a subscription's publishers), and has to
        cover every endpoint this runner sees the node own (one it lacks was created since:
        a node reports all it has). Then each endpoint must have matched as many peers as
        it can match in the node's own graph view and in the runner's (one rclpy holds no
        object of, a lifecycle node's transition_event, says nothing of its matching and is
        not waited for)."""
        from mts_nodes.framework import matching

        other = {matching.PUB: matching.SUB, matching.SUB: matching.PUB}
        out = []
        for name, (received, ns, report) in sorted(self.matching.items()):
            owns = [
                (kind, topic)
                for topic, (pubs, subs) in view.items()
                for kind, infos in ((matching.PUB, pubs), (matching.SUB, subs))
                if any(matching.owned_by(i, name, ns) for i in infos)
            ]
            if not owns:
                continue  # not in this runner's view (gone, or not discovered yet: a change to come)
            uncovered = sorted(
                f"{'publisher' if kind == matching.PUB else 'subscription'} {topic}"
                for kind, topic in owns
                if (kind, topic) not in report
            )
            if uncovered:
                out.append(f"{name}: no report since its {uncovered[0]} appeared")
                continue
            due = {(t, other[k]) for k, t in report}
            stale = sorted(k for k in due if received < changed_at.get(k, 0.0) + self.REPORT_MARGIN)
            if stale:
                topic, kind = stale[0]
                what = "publishers" if kind == matching.PUB else "subscriptions"
                out.append(f"{name}: no report since the {what} of {topic} changed")
                continue
            for (kind, topic), (m, can) in sorted(report.items()):
                if topic not in view:
                    continue  # gone since
                pubs, subs = view[topic]
                mine, theirs = (pubs, subs) if kind == matching.PUB else (subs, pubs)
                ours, _seen = matching.matchable(
                    [i for i in mine if matching.owned_by(i, name, ns)], theirs, kind
                )
                need = max(can, ours)
                if m < need and m != matching.UNKNOWN:
                    side = "publisher" if kind == matching.PUB else "subscription"
                    peers = "subscriptions" if kind == matching.PUB else "publishers"
                    out.append(f"{name}: {side} {topic} matched {m} of {need} {peers}")
        return out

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
