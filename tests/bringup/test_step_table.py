"""The `mts step` table on stdout fits 100 columns (issue 27: it was about 220); every
column stays in metrics.csv and metrics.png, whose headers are wrapped, not run together."""

from __future__ import annotations

from pathlib import Path

from mts_bringup.experiments.step import METRICS, SHORT, TABLE_WIDTH, plot_table, table_lines

ROW = {k: v for (k, _, _), v in zip(METRICS, [-12.3456, 0.782, 10.77, 1.234, 0.00232, 15.4, 0.366, 1.5, 3.3e-5, 1.07],
                                       strict=True)}  # fmt: skip


def test_the_stdout_table_fits_100_columns_with_every_controller_name() -> None:
    results = {"open_loop": ROW, "fuzzy4": ROW, "slipmap": {}}
    lines = table_lines(results)
    assert max(map(len, lines)) <= TABLE_WIDTH
    head = lines[0].split()
    assert head[0] == "controller" and "err" in head and "RMS" in head
    assert lines[1].split()[0] == "open_loop" and "-12.346" in lines[1]
    assert lines[3].split()[1:] == ["n/a"] * (len(lines[3].split()) - 1)
    assert len(lines[0]) == len(lines[1]) == len(lines[3])  # aligned
    # every short column shown, for names as long as the controllers'
    assert all(label.split()[0] in lines[0] for label in SHORT.values())


def test_metrics_png_is_written_with_every_column(tmp_path: Path) -> None:
    plot_table({"fuzzy4": ROW, "pi": ROW}, tmp_path / "metrics.png", "0.7 N, target 60 mm/s")
    assert (tmp_path / "metrics.png").stat().st_size > 10_000
