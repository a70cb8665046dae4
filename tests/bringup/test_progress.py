"""Graph-run progress (issue 27): tqdm on a terminal (elapsed and ETA, one line rewritten),
one plain line per 10 % in a log or a pipe."""

from __future__ import annotations

import io
import re

from mts_bringup.experiments.common import Progress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_a_tqdm_bar_with_elapsed_and_eta_on_one_line() -> None:
    out = _Tty()
    bar = Progress("feeding one sheet", stream=out)
    for i in range(11):
        bar.update(i / 10, f"t = {i * 0.5:5.2f} s")
    bar.done()
    text = out.getvalue()
    frames = [f for f in text.split("\r") if f.strip()]
    assert text.endswith("\n") and text.count("\n") == 1  # one line, rewritten in place
    assert re.search(r"feeding one sheet \|#+\| 100% \[\d\d:\d\d<\d\d:\d\d\], done$", frames[-1].rstrip("\n"))
    assert any("t =  2.50 s" in f and " 50% [" in f for f in frames)
    assert all(len(f.rstrip("\n")) <= 100 for f in frames)


def test_a_log_gets_one_plain_line_per_10_percent() -> None:
    out = io.StringIO()
    bar = Progress("step (2 runs)", stream=out)
    for i in range(101):
        bar.update(i / 100)
    bar.done()
    lines = out.getvalue().splitlines()
    assert lines[0] == "step (2 runs): 0% " and lines[-1] == "step (2 runs): done"
    assert len(lines) == 12 and "\r" not in out.getvalue()
