"""runner.process.Proc: how the launcher ends a process that outlives its stop grace."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from types import SimpleNamespace

from mts_bringup.runner.process import STACKS_GRACE, Proc


def test_a_process_past_its_grace_prints_its_stacks_before_the_sigkill(tmp_path: Path) -> None:
    """A node process that ignores its stop signal (stuck): past the grace the launcher sends
    SIGUSR1, the process's faulthandler prints every thread's stack (the log shows where it
    hung: here in ``stuck_here``), and then it is killed. Before, it was killed without a word
    (CI's line_velocity_estimator -9)."""
    script = tmp_path / "stuck.py"
    script.write_text(
        textwrap.dedent("""
        import faulthandler, signal, sys, time
        faulthandler.register(signal.SIGUSR1, all_threads=True)  # as run_nodes does
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        def stuck_here():
            print("up", flush=True)
            while True:
                time.sleep(0.05)
        stuck_here()
    """)
    )
    lines: list[str] = []
    out = SimpleNamespace(write=lambda text: lines.append(text), flush=lambda: None)
    proc = Proc(SimpleNamespace(name="stuck"), tmp_path, out, None)  # type: ignore[arg-type]
    proc.popen = subprocess.Popen(
        [sys.executable, str(script)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    proc._thread = threading.Thread(target=proc._relay, args=(proc.popen,), daemon=True)
    proc._thread.start()
    end = time.monotonic() + 20
    while not any("up" in line for line in lines) and time.monotonic() < end:
        time.sleep(0.05)
    proc.signal(signal.SIGINT)
    t0 = time.monotonic()
    rc = proc.wait(0.5)
    took = time.monotonic() - t0
    text = "".join(lines)
    assert rc == -signal.SIGKILL, (rc, text)
    assert 0.5 <= took < 0.5 + STACKS_GRACE + 3.0, took
    assert "[stuck] " in text and "in stuck_here" in text and "Current thread" in text, text
