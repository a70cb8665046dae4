"""One process of a running graph: started with the graph's environment and its node's
parameter file, its output relayed line by line with its name in front (and to its log
file), signalled, waited for."""

from __future__ import annotations

import collections
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import IO

from mts_bringup.ament import executable
from mts_bringup.graph.model import ProcessSpec

PARAMETERS_REFUSED = 2  # a node's exit status when it refuses its parameters at start-up
STACKS_GRACE = 1.0  # s between the SIGUSR1 that asks a hung process for its stacks and the SIGKILL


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
            # past its grace: SIGUSR1 first, which a node process answers by printing every
            # thread's stack (run_nodes registers it with faulthandler, in C: it works even
            # if the process is stuck holding the GIL), so the log shows where it hung; then
            # SIGKILL
            try:
                self.popen.send_signal(signal.SIGUSR1)
                rc = self.popen.wait(STACKS_GRACE)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                self.popen.kill()
                rc = self.popen.wait()
        if self._thread:
            self._thread.join(timeout=2.0)
        return rc
