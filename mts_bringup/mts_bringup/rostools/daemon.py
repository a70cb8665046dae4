"""The graph daemon, as ros2cli's: one background process per ROS domain that keeps the graph.

A listing (`mts topic list`, `node list`, `service list`, tab completion) asks the daemon of
its domain for the graph instead of discovering it itself: a fresh process's discovery takes
seconds and on a loaded machine ends at a different moment each time, so five rounds on one
unchanged graph gave five answers; the daemon has been watching the graph all along and gives
the same answer each time, at once. The first listing starts the daemon (as `ros2` does) and
waits for its graph to settle (the same rule as without it, :func:`session.settled`).

* **One per domain and discovery set-up**: the key is the ROS domain id plus a hash of the
  variables that change what DDS discovers (discovery range, static peers, localhost-only, the
  rmw, its configuration files), so a shell sourced into a run's ros_env and one that is not
  never share a daemon. Its socket, pid and log live in ``$XDG_RUNTIME_DIR/mts`` (else
  ``/tmp/mts-<uid>``, mode 0700).
* **The daemon** (``python -m mts_bringup.rostools.daemon``) runs a hidden node
  (``_mts_daemon_<domain>_<pid>``, left out of `node list` as ros2's is), reads the whole
  graph (names, types, each node's endpoints, each topic's counts) every ``REFRESH`` s and
  answers JSON requests on a Unix socket. It exits after ``--timeout`` s (2 h, ros2's default)
  without a request, or on `mts daemon stop`.
* **Never trusted stale**: each answer carries the age of the daemon's last graph read and its
  code version. A daemon that does not answer within ``REPLY_TIMEOUT``, whose graph loop has
  not run for ``HUNG`` s, or that runs other code than this is killed and started again; one
  that died is started again. If none can be started the listing discovers the graph itself,
  as with ``--no-daemon``.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

REFRESH = 0.2  # s: the daemon reads the graph this often
REPLY_TIMEOUT = 0.5  # s: a daemon that takes longer to answer is hung
HUNG = 2.0  # s: a daemon whose graph loop has not run this long is hung
START_TIMEOUT = 10.0  # s: longest wait for a started daemon's socket (ros2 daemon start: 10 s)
IDLE_TIMEOUT = 7200.0  # s: a daemon with no request this long exits (ros2's default)
POLL = 0.05  # s: how often a listing asks a daemon whose graph has not settled yet
# what changes the graph DDS discovers: a daemon serves only callers that agree on all of it
DISCOVERY_ENV = (
    "ROS_DOMAIN_ID",
    "ROS_AUTOMATIC_DISCOVERY_RANGE",
    "ROS_STATIC_PEERS",
    "ROS_LOCALHOST_ONLY",
    "RMW_IMPLEMENTATION",
    "CYCLONEDDS_URI",
    "FASTRTPS_DEFAULT_PROFILES_FILE",
    "FASTDDS_DEFAULT_PROFILES_FILE",
    "ROS_DISCOVERY_SERVER",
    "ZENOH_SESSION_CONFIG_URI",
)
MODULE = "mts_bringup.rostools.daemon"


def _version() -> str:
    """The daemon's code: this file's and the settle rule's (session.py) contents."""
    h = hashlib.sha256()
    for f in (Path(__file__), Path(__file__).with_name("session.py")):
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


VERSION = _version()


def domain() -> str:
    return os.environ.get("ROS_DOMAIN_ID", "").strip() or "0"


def key(env: dict[str, str] | None = None) -> str:
    """``<domain>-<hash of the discovery set-up>``: which daemon serves this environment."""
    env = dict(os.environ) if env is None else env
    dom = env.get("ROS_DOMAIN_ID", "").strip() or "0"  # unset is domain 0
    fields = "\0".join(dom if k == "ROS_DOMAIN_ID" else env.get(k, "") for k in DISCOVERY_ENV)
    return f"{dom}-{hashlib.sha256(fields.encode()).hexdigest()[:10]}"


def runtime_dir() -> Path:
    xdg = os.environ.get("XDG_RUNTIME_DIR", "")
    base = Path(xdg) / "mts" if xdg and os.access(xdg, os.W_OK) else Path(f"/tmp/mts-{os.getuid()}")
    base.mkdir(mode=0o700, parents=True, exist_ok=True)
    return base


class Paths:
    def __init__(self, k: str | None = None) -> None:
        k = k or key()
        d = runtime_dir()
        self.socket = d / f"daemon-{k}.sock"
        self.pid = d / f"daemon-{k}.pid"
        self.lock = d / f"daemon-{k}.lock"
        self.log = d / f"daemon-{k}.log"


# --- the graph as the daemon reads it and a listing sees it -----------------------------------


def read_graph(node: Any) -> dict[str, Any]:
    """Everything a listing asks of the graph, read once from ``node``."""
    nodes = sorted(node.get_node_names_and_namespaces())
    topics = sorted(node.get_topic_names_and_types())
    by_node: dict[str, dict[str, Any]] = {}
    for n, ns in nodes:
        try:
            by_node[f"{ns}\0{n}"] = {
                "pubs": node.get_publisher_names_and_types_by_node(n, ns),
                "subs": node.get_subscriber_names_and_types_by_node(n, ns),
                "srvs": node.get_service_names_and_types_by_node(n, ns),
                "clients": node.get_client_names_and_types_by_node(n, ns),
            }
        except Exception:  # the node left between the two calls: next read
            continue
    return {
        "nodes": [list(x) for x in nodes],
        "topics": [[n, list(t)] for n, t in topics],
        "services": [[n, list(t)] for n, t in sorted(node.get_service_names_and_types())],
        "by_node": {k: {e: [[n, list(t)] for n, t in v] for e, v in d.items()} for k, d in by_node.items()},
        "counts": {n: [node.count_publishers(n), node.count_subscribers(n)] for n, _ in topics},
    }


class GraphView:
    """The graph queries of an rclpy node, answered from a graph the daemon read: what the
    listing verbs' snapshot functions call (ros2cli's DaemonNode is the same idea)."""

    def __init__(self, graph: dict[str, Any]) -> None:
        self._g = graph

    def get_node_names_and_namespaces(self) -> list[tuple[str, str]]:
        return [(n, ns) for n, ns in self._g["nodes"]]

    def get_topic_names_and_types(self) -> list[tuple[str, list[str]]]:
        return [(n, list(t)) for n, t in self._g["topics"]]

    def get_service_names_and_types(self) -> list[tuple[str, list[str]]]:
        return [(n, list(t)) for n, t in self._g["services"]]

    def count_publishers(self, topic: str) -> int:
        return int(self._g["counts"].get(topic, [0, 0])[0])

    def count_subscribers(self, topic: str) -> int:
        return int(self._g["counts"].get(topic, [0, 0])[1])

    def _of(self, name: str, ns: str, what: str) -> list[tuple[str, list[str]]]:
        d = self._g["by_node"].get(f"{ns}\0{name}")
        if d is None:
            raise RuntimeError(f"node {ns.rstrip('/')}/{name} not in the graph")
        return [(n, list(t)) for n, t in d[what]]

    def get_publisher_names_and_types_by_node(self, name: str, ns: str) -> list[tuple[str, list[str]]]:
        return self._of(name, ns, "pubs")

    def get_subscriber_names_and_types_by_node(self, name: str, ns: str) -> list[tuple[str, list[str]]]:
        return self._of(name, ns, "subs")

    def get_service_names_and_types_by_node(self, name: str, ns: str) -> list[tuple[str, list[str]]]:
        return self._of(name, ns, "srvs")

    def get_client_names_and_types_by_node(self, name: str, ns: str) -> list[tuple[str, list[str]]]:
        return self._of(name, ns, "clients")


def _shape(graph: dict[str, Any]) -> str:
    return json.dumps(graph, sort_keys=True)


# --- the daemon ---------------------------------------------------------------------------------


class _Keeper:
    """The daemon's graph: read every REFRESH s; settled as session.settled decides."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.started = time.monotonic()
        self.graph = read_graph(node)
        self.shape = _shape(self.graph)
        self.changed = self.started
        self.tick = self.started
        self.complete = False
        self.lock = threading.Lock()

    def refresh(self) -> None:
        from mts_bringup.rostools.session import graph_complete

        g = read_graph(self.node)
        shape = _shape(g)
        complete = graph_complete(GraphView(g))
        now = time.monotonic()
        with self.lock:
            if shape != self.shape:
                self.graph, self.shape, self.changed = g, shape, now
            self.complete = complete
            self.tick = now

    def answer(self) -> dict[str, Any]:
        """The graph, and whether it has settled: unchanged for SETTLE s with every node's
        endpoints seen (session.graph_complete), or unchanged for DEFAULT_SPIN_TIME s (a node
        that never shows a service would otherwise hold every listing for its whole spin time;
        the daemon has watched that graph stand still as long as a listing would wait)."""
        from mts_bringup.rostools.session import DEFAULT_SPIN_TIME, MIN_LISTING, SETTLE

        now = time.monotonic()
        with self.lock:
            still = now - self.changed
            return {
                "version": VERSION,
                "pid": os.getpid(),
                "loop_age": now - self.tick,
                "settled": now - self.started >= MIN_LISTING
                and still >= SETTLE
                and (self.complete or still >= DEFAULT_SPIN_TIME),
                "graph": self.graph,
            }


def serve(timeout: float) -> int:
    """The daemon's main: bind the socket (the caller holds the start lock), read the graph,
    answer requests; exit after ``timeout`` s without one, on a stop request or a signal."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    paths = Paths()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"_mts_daemon_{domain()}_{os.getpid()}", start_parameter_services=False)
    keeper = _Keeper(node)
    last_request = [time.monotonic()]
    with contextlib.suppress(FileNotFoundError):
        paths.socket.unlink()
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    srv.bind(str(paths.socket))
    srv.listen(16)
    paths.pid.write_text(f"{os.getpid()}\n")

    def handle(conn: socket.socket) -> None:
        with conn:
            conn.settimeout(2.0)
            try:
                req = json.loads(_read_line(conn) or "{}")
            except (OSError, ValueError):
                return
            last_request[0] = time.monotonic()
            op = req.get("op")
            if op == "stop":
                reply: dict[str, Any] = {"stopping": True, "pid": os.getpid()}
            else:
                reply = keeper.answer()
            with contextlib.suppress(OSError):
                conn.sendall(json.dumps(reply).encode() + b"\n")
            if op == "stop":
                # only once the answer is out: the main thread exits the process at once,
                # and this thread with it (a stop answered by nothing read as "not running")
                stop.set()

    def accept() -> None:
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            threading.Thread(target=handle, args=(conn,), daemon=True).start()

    threading.Thread(target=accept, name="daemon_accept", daemon=True).start()
    print(f"mts daemon {os.getpid()}: domain {domain()}, socket {paths.socket}", flush=True)
    try:
        while not stop.wait(REFRESH):
            try:
                keeper.refresh()
            except Exception as e:  # a graph query that failed: the loop's age shows it if it lasts
                print(
                    f"mts daemon {os.getpid()}: reading the graph failed: {type(e).__name__}: {e}", flush=True
                )
            if time.monotonic() - last_request[0] > timeout:
                print(f"mts daemon {os.getpid()}: no request for {timeout:g} s, exiting", flush=True)
                break
    finally:
        srv.close()
        # the socket and pid file are this daemon's only while they name it
        if _pid_of(paths) == os.getpid():
            for f in (paths.socket, paths.pid):
                with contextlib.suppress(FileNotFoundError):
                    f.unlink()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _read_line(conn: socket.socket) -> str:
    buf = bytearray()
    while not buf.endswith(b"\n"):
        chunk = conn.recv(65536)
        if not chunk:
            break
        buf.extend(chunk)
    return buf.decode()


# --- the callers' side ---------------------------------------------------------------------------


class DaemonError(Exception):
    """No daemon could answer (the caller discovers the graph itself)."""


def _pid_of(paths: Paths) -> int | None:
    try:
        return int(paths.pid.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _is_daemon(pid: int) -> bool:
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False
    return MODULE.encode() in cmd


def request(paths: Paths, op: str = "graph", timeout: float = REPLY_TIMEOUT) -> dict[str, Any]:
    """One request to the daemon; DaemonError when there is none or it does not answer."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout)
    try:
        s.connect(str(paths.socket))
        s.sendall(json.dumps({"op": op}).encode() + b"\n")
        line = _read_line(s)
    except (TimeoutError, OSError) as e:
        raise DaemonError(f"no answer from {paths.socket}: {e}") from None
    finally:
        s.close()
    try:
        return dict(json.loads(line))
    except ValueError:
        raise DaemonError(f"an answer from {paths.socket} that is not JSON: {line[:80]!r}") from None


@contextlib.contextmanager
def _start_lock(paths: Paths) -> Iterator[None]:
    with open(paths.lock, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _kill(paths: Paths) -> None:
    pid = _pid_of(paths)
    if pid is not None and _is_daemon(pid):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
        end = time.monotonic() + 2.0
        while _is_daemon(pid) and time.monotonic() < end:
            time.sleep(0.01)
    for f in (paths.socket, paths.pid):
        with contextlib.suppress(FileNotFoundError):
            f.unlink()


def healthy(reply: dict[str, Any]) -> str | None:
    """Why an answer cannot be trusted (other code, a graph loop that stopped), None if it can."""
    if reply.get("version") != VERSION:
        return f"it runs other code (version {reply.get('version')}, this is {VERSION})"
    if float(reply.get("loop_age", 1e9)) > HUNG:
        return f"its graph was last read {float(reply.get('loop_age', 0)):.1f} s ago"
    return None


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the process that started it ends (prctl
    PR_SET_PDEATHSIG), so a daemon started beside a graph cannot outlive a killed launcher."""
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG


def ensure(
    paths: Paths | None = None,
    timeout: float = IDLE_TIMEOUT,
    env: dict[str, str] | None = None,
    bound: bool = False,
) -> tuple[dict[str, Any], bool]:
    """The answer of a running, healthy daemon, started (or restarted) if need be; and whether
    it was started here. ``env``: the environment it serves (default this process's);
    ``bound``: a daemon started here ends with this process (call from the main thread: the
    bond is to the thread that starts it). DaemonError if none can be started."""
    env = dict(os.environ) if env is None else env
    paths = paths or Paths(key(env))
    with contextlib.suppress(DaemonError):
        reply = request(paths)
        if healthy(reply) is None:
            return reply, False
    with _start_lock(paths):
        with contextlib.suppress(DaemonError):  # another caller started one meanwhile
            reply = request(paths)
            if healthy(reply) is None:
                return reply, False
        _kill(paths)  # dead, hung or stale: never trusted
        log = open(paths.log, "a")
        try:
            subprocess.Popen(
                [sys.executable, "-m", MODULE, "--serve", "--timeout", str(timeout)],
                stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=True,
                env=env, cwd="/", preexec_fn=_die_with_parent if bound else None,
            )  # fmt: skip
        finally:
            log.close()
        end = time.monotonic() + START_TIMEOUT
        while time.monotonic() < end:
            with contextlib.suppress(DaemonError):
                reply = request(paths)
                if healthy(reply) is None:
                    return reply, True
            time.sleep(0.05)
    raise DaemonError(f"the daemon did not start within {START_TIMEOUT:g} s (its log: {paths.log})")


def settled_graph(spin_time: float) -> GraphView:
    """The graph once the daemon's has settled, or as it is after ``spin_time`` s: the same rule
    as a listing without the daemon. DaemonError when no daemon can answer."""
    from mts_bringup.rostools.session import check_stop

    start = time.monotonic()
    paths = Paths()
    reply, _ = ensure(paths)
    while not reply.get("settled") and time.monotonic() - start < spin_time:
        check_stop()
        time.sleep(POLL)
        try:
            reply = request(paths)
        except DaemonError:
            reply, _ = ensure(paths)  # it died meanwhile: a new one
        if healthy(reply) is not None:
            reply, _ = ensure(paths)
    return GraphView(reply["graph"])


def running(paths: Paths | None = None) -> dict[str, Any] | None:
    """The running daemon's answer, None if there is none that answers."""
    try:
        return request(paths or Paths())
    except DaemonError:
        return None


def stop(paths: Paths | None = None) -> bool:
    """Stop this environment's daemon; False if none was running (a hung one is killed)."""
    paths = paths or Paths()
    pid = _pid_of(paths)
    try:
        request(paths, "stop")
    except DaemonError:
        if pid is not None and _is_daemon(pid):
            _kill(paths)
            return True
        return False
    end = time.monotonic() + START_TIMEOUT
    while pid is not None and _is_daemon(pid) and time.monotonic() < end:
        time.sleep(0.02)
    if pid is not None and _is_daemon(pid):
        _kill(paths)
    return True


class LaunchedGraphDaemon:
    """The daemon of a graph ``mts launch`` starts: started beside it (so that the first listing
    is as quick as the next; discovery of a whole graph takes a fresh process 3-5 s on a loaded
    2-core machine) and stopped with it, unless one was running before. Starting it costs the
    launch the time its socket takes to appear (about 0.3 s)."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = env
        self.started = False
        with contextlib.suppress(DaemonError, OSError):  # no daemon: the listings discover themselves
            _, self.started = ensure(env=self.env, bound=True)  # bound: a SIGKILLed launcher's ends too

    def close(self) -> None:
        if self.started:
            stop(Paths(key(self.env)))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=f"python -m {MODULE}", description=__doc__.split("\n")[0])
    p.add_argument(
        "--serve", action="store_true", help="run the daemon of this environment (in the foreground)"
    )
    p.add_argument("--timeout", type=float, default=IDLE_TIMEOUT, help="s without a request before it exits")
    a = p.parse_args(argv)
    if not a.serve:
        p.error("--serve: the daemon is started by the listings or `mts daemon start`")
    return serve(a.timeout)


if __name__ == "__main__":
    raise SystemExit(main())
