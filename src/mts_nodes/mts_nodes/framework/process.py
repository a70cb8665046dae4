"""A node process: main() (:func:`run`, :func:`run_nodes`), its executor, the safe stop on
SIGINT/SIGTERM before the context ends, exit codes, and real-time scheduling."""

import faulthandler
import gc
import signal
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any, Protocol, runtime_checkable

import rclpy
from rclpy._rclpy_pybind11 import RCLError  # a failed rcl call: rclpy exports it from nowhere else
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from mts_nodes.framework.params import ParameterError


# --- main() --------------------------------------------------------------------------------
class _Exit:
    """An exit a node asked for (``exit_process``), which ``run_nodes`` carries out."""

    code: int | None = None


def exit_process(code: int, reason: str) -> None:
    """End this node process with exit status ``code``, from any thread: ``reason`` goes to
    stderr at once (the launcher shows it), then the spin loop stops and the nodes' safe
    stops run as on SIGINT. For a failure the node cannot carry on after (its recorder
    cannot write), where staying up would only look healthy."""
    print(f"error: {reason}", file=sys.stderr, flush=True)
    _Exit.code = code


# s from the stop signal to the end of the process, at most: a stop still running then (a
# callback or the middleware's teardown hung) prints every thread's stack to stderr and the
# process exits with status 1, before the launcher's 10 s grace runs out and it kills
# without a word. A stop takes well under it: the safe stops (the stepper waits 0.5 s at
# most for the plant's acknowledgement) and the delivery of the last samples (5 s at most).
# ``MTS_STOP_DEADLINE`` (s) sets another, for a launcher with a longer grace.
STOP_DEADLINE = 8.0
STOP_DEADLINE_ENV = "MTS_STOP_DEADLINE"


def _stop_deadline() -> float:
    import os

    try:
        value = float(os.environ.get(STOP_DEADLINE_ENV, "") or STOP_DEADLINE)
    except ValueError:
        value = STOP_DEADLINE
    return value if 0.0 < value < 3600.0 else STOP_DEADLINE


class _Stop:
    """The SIGINT/SIGTERM handler of a node process. While the process starts (imports done,
    the nodes being built: a controller compiles its kernels, 1-3 s and far more on a loaded
    machine) a stop signal ends the start-up at once (KeyboardInterrupt), except inside an
    ``uninterruptible`` step (a device's autostart transitions), where it is acted on when
    the node is built. The first signal arms the stop deadline."""

    def __init__(self) -> None:
        self.requested = False
        self.signum = 0
        self.starting = True
        self.critical = 0
        self.deadline = _stop_deadline()

    def __call__(self, signum: int, _frame: Any) -> None:
        first = not self.requested
        self.requested = True
        self.signum = signum
        if first:
            # a C thread of its own: it acts even if the stop hangs holding the GIL
            faulthandler.dump_traceback_later(self.deadline, exit=True)
        if first and self.starting and not self.critical:
            raise KeyboardInterrupt


_STOP: _Stop | None = None  # the running process's handler (run_nodes)


@contextmanager
def uninterruptible() -> Iterator[None]:
    """A start-up step a stop signal must not cut in half: a device node's own configure and
    activate (``DeviceNode.autostart``), which a KeyboardInterrupt could leave with an output
    enabled and no node to stop it. A signal that arrives meanwhile is acted on once the node
    is built: run_nodes then builds nothing more and stops what it built."""
    stop = _STOP
    if stop is None:
        yield
        return
    stop.critical += 1
    try:
        yield
    finally:
        stop.critical -= 1


def default_executor() -> Any:
    """The executor a node process spins: rclpy's EventsExecutor when available (it costs a
    fraction of the CPU per callback of the wait-set executors, which matters in a lockstep
    graph where every sample crosses five processes), else SingleThreadedExecutor.
    ``MTS_EXECUTOR=single`` forces the latter. The EventsExecutor is only ever driven with
    ``spin_once``: in the Jazzy wheels its ``spin()`` delivered no message, spun a core at
    100 % and ignored SIGTERM, where a ``spin_once`` loop delivered every one."""
    import os

    if os.environ.get("MTS_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except Exception:  # not built into this rclpy
            pass
    return SingleThreadedExecutor()


def run(
    node_factory: Callable[[], Node],
    args: list[str] | None = None,
    executor_factory: Callable[[], Any] = default_executor,
) -> int:
    """Run one node in its own process until SIGINT/SIGTERM or shutdown (see run_nodes)."""
    return run_nodes([node_factory], args, executor_factory)


SCHED_ENV = "MTS_SCHED_FIFO"  # real-time priority (1-99) the launcher asks a process to run at
_REFUSED = False  # the warning below was printed


def apply_realtime_scheduling(environ: Mapping[str, str] | None = None, lock_memory: bool = True) -> str:
    """Put the thread that runs the nodes' callbacks under SCHED_FIFO at the priority
    ``MTS_SCHED_FIFO`` names. A thread a node starts itself before that (a watch or poll
    loop) calls it too, first thing, with ``lock_memory`` false: a thread keeps the policy it
    started with, and the memory is locked once, by run_nodes, after start-up (a watch thread
    that locked it first would fault the whole process in before its first look).

    ``run_nodes`` calls it once start-up is over (imports, numba, the nodes built, rclpy's
    and DDS's threads started) and just before the executor spins. Linux schedules each
    thread on its own: the calling thread goes real-time (and the threads it starts later
    inherit it); DDS's threads, already running, stay under the normal scheduler. Two things
    must not run above the ordinary processes:

    * start-up: a respawned controller spends 2-3 s of CPU importing and compiling; under
      SCHED_FIFO it took a core from the rest of the loop, which on two cores then missed
      its deadlines for seconds;
    * the middleware's threads: Fast DDS's resend thread of reliable writers
      (``dds.asyn``), spinning toward a reader that had been killed or that it starved (a
      reader in an ordinary process), livelocked two loop processes at 100 % CPU while it
      ran under SCHED_FIFO (and an orphaned one spun for 20 minutes).

    A loop process then wakes within microseconds of its message however busy the machine's
    ordinary processes keep the cores. Where the OS refuses (no root or CAP_SYS_NICE, an
    RLIMIT_RTPRIO of 0, a container without the capability) the process runs under the
    normal scheduler and says so once on stderr: the graph works, only its latency under
    load is worse. The kernel's real-time throttling (sched_rt_runtime_us, 95 % by default)
    still leaves ordinary processes their share. Returns what was done, for the log."""
    import os

    global _REFUSED
    value = (environ if environ is not None else os.environ).get(SCHED_ENV, "").strip()
    if not value:
        return ""
    try:
        priority = int(value)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (ValueError, OSError, AttributeError) as e:
        reason = getattr(e, "strerror", None) or str(e)
        if _REFUSED:  # said once a process: its other threads are refused alike
            return "normal scheduler"
        _REFUSED = True
        print(
            f"warning: SCHED_FIFO priority {value} refused ({reason}): running under the normal "
            "scheduler (grant CAP_SYS_NICE or an rtprio limit to get real-time scheduling)",
            file=sys.stderr,
            flush=True,
        )
        return "normal scheduler"
    if not lock_memory:
        return f"SCHED_FIFO {priority}"
    # and no page fault in the loop: memory mapped now and later stays resident
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        locked = libc.mlockall(1 | 2) == 0  # MCL_CURRENT | MCL_FUTURE
    except (OSError, AttributeError):
        locked = False
    return f"SCHED_FIFO {priority}" + (", memory locked" if locked else "")


def name_os_thread(name: str | None = None) -> None:
    """Give the calling thread ``name`` (default: its Python name; the first 15 bytes) as the
    OS sees it (prctl PR_SET_NAME: /proc/<pid>/task/<tid>/comm, ``top -H``, ``ps -L``), so
    that a node's own threads can be told from DDS's. CPython names its threads for Python
    only."""
    import threading

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(15, (name or threading.current_thread().name).encode()[:15], 0, 0, 0)  # PR_SET_NAME
    except (OSError, AttributeError):
        pass


def node_thread() -> str:
    """First thing in a thread a node starts itself before run_nodes makes the executor's
    thread real-time (a watch or poll loop): the thread named to the OS after its Python name,
    and under the process's SCHED_FIFO (a thread keeps the policy it started with; the memory
    is locked once, by run_nodes). Returns what was done ("" without MTS_SCHED_FIFO)."""
    name_os_thread()
    return apply_realtime_scheduling(lock_memory=False)


def wait_until_delivered(nodes: Sequence[Node], budget: float = 5.0) -> bool:
    """Wait (at most ``budget`` s in all) until every reliable reader has acknowledged
    everything these nodes published. A process that exits sooner takes with it the samples
    a lagging reader has not fetched yet (DDS resends a lost sample from the writer's
    history, which ends with the writer): on a loaded machine the recorder, stopped last,
    would miss the run's last second. True when everything was delivered in time."""
    from rclpy.duration import Duration

    end = time.monotonic() + budget
    done = True
    for node in nodes:
        for pub in list(node.publishers):
            if pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                continue
            left = end - time.monotonic()
            try:
                ok = left > 0 and pub.wait_for_all_acked(Duration(seconds=left))
            except Exception:  # a publisher already destroyed
                continue
            done = done and bool(ok)
    return done


@runtime_checkable
class SafeStop(Protocol):
    """A node whose stop must leave its outside world safe before the context ends: the one
    declared hook run_nodes calls on a stop signal (and launch_ros' shutdown through it). It
    does one thing, whatever the node: bring what the node drives or holds to its safe state
    and say so while the context can still carry it: a driver disables its output and
    publishes that, the recorder closes its bag, a reader closes its device. It must be quick
    (before STOP_DEADLINE), idempotent, and must not raise."""

    def safe_stop(self) -> None: ...


@runtime_checkable
class AutoStart(Protocol):
    """A lifecycle node that may bring itself up when its process starts (its ``autostart``
    parameter: a node run alone, ``mts run`` or ``ros2 run``, without a launcher to drive
    it). run_nodes calls it once every node of the process is built, never the node's own
    constructor: the transitions come from outside the node, as a launcher's would. It
    configures and activates when the parameter says so, and raises ParameterError with the
    reason when configure fails (the process then exits with 2)."""

    def autostart(self) -> None: ...


def run_nodes(
    node_factories: Sequence[Callable[[], Node]],
    args: list[str] | None = None,
    executor_factory: Callable[[], Any] = default_executor,
) -> int:
    """Run nodes in this process, on one executor, until SIGINT/SIGTERM or shutdown.

    Once every node is built, those that are :class:`AutoStart` bring themselves up when their
    ``autostart`` parameter says so. On a stop signal the ``safe_stop()`` of each node that is
    :class:`SafeStop` runs while the context is still alive (a driver disables its output
    and publishes that), then the nodes are
    destroyed in reverse order and the context shut down. A stop signal during start-up
    ends it at once (``_Stop``) and stops the nodes built so far; a stop that has not ended
    the process ``STOP_DEADLINE`` s after the signal prints every thread's stack and exits
    with status 1. A ParameterError at start-up exits with status 2 and the reason on
    stderr, after the safe stop of the nodes built before it. ``MTS_SCHED_FIFO`` in the environment
    asks for real-time scheduling of the executor's thread once the nodes are built
    (``apply_realtime_scheduling``).
    """
    global _STOP
    # SIGUSR1 prints every thread's stack and goes on (the launcher asks a process that
    # outlived its stop grace, just before it kills it); a fatal signal prints them too
    faulthandler.enable()
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = _STOP = _Stop()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    nodes: list[Node] = []
    executor: Any = None
    code = 0
    try:
        try:
            for factory in node_factories:
                nodes.append(factory())
                if stop.requested:
                    break  # a signal during an uninterruptible step: build nothing more
            # the nodes that bring themselves up (autostart): now that all are built
            for node in nodes:
                if stop.requested:
                    break
                if isinstance(node, AutoStart):
                    node.autostart()
            stop.starting = False
        except ParameterError as e:
            stop.starting = False
            print(f"error: {e}", file=sys.stderr)
            code = 2  # the nodes built before it (a container's) still stop safely
        except KeyboardInterrupt:
            stop.starting = False  # a stop signal during start-up: stop what was built
        if not stop.requested and not code:
            executor = executor_factory()
            for node in nodes:
                executor.add_node(node)
            # what start-up allocated (modules, numba, the plant) lives as long as the
            # process: keep it out of the collector, whose full passes would otherwise walk
            # all of it between two samples
            gc.collect()
            gc.freeze()
            apply_realtime_scheduling()  # start-up done: the callbacks' thread alone goes real-time
        while executor is not None and rclpy.ok() and not stop.requested and _Exit.code is None:
            try:
                executor.spin_once(timeout_sec=0.05)
            except RCLError as e:
                # rclpy's lifecycle service raises on a transition the state machine does
                # not have (a duplicate request): refuse it, do not let it end the process
                if "lifecycle" not in str(e):
                    raise
                print(f"error: lifecycle request refused: {e}", file=sys.stderr)
        stopped = False
        for node in nodes:
            if isinstance(node, SafeStop) and rclpy.ok():
                node.safe_stop()
                stopped = True
        if stopped and executor is not None:
            # give the last messages a moment on the wire
            for _ in range(5):
                executor.spin_once(timeout_sec=0.01)
        wait_until_delivered(nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            try:
                node.destroy_node()
            except Exception:
                pass
        rclpy.try_shutdown()
    return code or _Exit.code or 0
