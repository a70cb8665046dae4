"""Counter sysfs encoder backend against a fake /sys/bus/counter tree, and wrap-around."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from mts_core.devices.counter_sysfs import CounterEncoder
from mts_core.devices.encoder import EncoderChannel
from mts_core.devices.sysfs import DeviceError


def fake_counter(root: Path, device: int = 0, function: str = "increase", ceiling: int | None = None) -> Path:
    d = root / f"counter{device}" / "count0"
    d.mkdir(parents=True)
    (d / "count").write_text("0\n")
    (d / "function").write_text(function + "\n")
    if ceiling is not None:
        (d / "ceiling").write_text(f"{ceiling}\n")
    return d


def test_open_selects_quadrature_x4_and_reads_the_count(tmp_path):
    d = fake_counter(tmp_path, 1)
    enc = CounterEncoder(tmp_path, device=1)
    enc.open()
    assert (d / "function").read_text().strip() == "quadrature x4"
    (d / "count").write_text("123456\n")
    assert enc.read() == 123456
    assert enc.modulus == 2**32


def test_counter_wrap_at_2_32_gives_continuous_angle_and_speed(tmp_path):
    d = fake_counter(tmp_path)
    enc = CounterEncoder(tmp_path)
    enc.open()
    ch = EncoderChannel(counts_per_rev=10000, radius=0.010, modulus=enc.modulus, min_counts=1)
    start = 2**32 - 30
    samples = []
    for k in range(4):  # 19 counts per 2 ms sample across the wrap
        (d / "count").write_text(f"{(start + 19 * k) % 2**32}\n")
        samples.append(ch.update(enc.read(), 0.002 * k))
    assert int((d / "count").read_text()) == 27  # the register wrapped past 2^32 - 1
    s = samples[-1]
    assert s is not None
    # 19 counts / 2 ms = 9500 counts/s = 0.95 rev/s -> 5.969 rad/s -> 59.69 mm/s
    assert s.velocity == pytest.approx(9500 * 2 * math.pi / 10000, rel=1e-12)
    assert s.surface_speed == pytest.approx(0.0596903, rel=1e-6)
    # position continues through the wrap: start read as -30 counts, then +57
    assert s.position == pytest.approx(27 * 2 * math.pi / 10000, rel=1e-12)


def test_counter_ceiling_sets_the_wrap_modulus(tmp_path):
    d = fake_counter(tmp_path, ceiling=65535, function="quadrature x4")
    enc = CounterEncoder(tmp_path)
    enc.open()
    assert enc.modulus == 65536
    ch = EncoderChannel(modulus=enc.modulus, min_counts=1)
    (d / "count").write_text("65530\n")
    ch.update(enc.read(), 0.0)
    (d / "count").write_text("10\n")
    s = ch.update(enc.read(), 0.002)
    assert s is not None and s.velocity == pytest.approx(16 / 0.002 * 2 * math.pi / 10000)


def test_missing_count_and_garbage_are_clear_errors(tmp_path):
    with pytest.raises(DeviceError, match="no counter count at .*counter4/count0/count"):
        CounterEncoder(tmp_path, device=4).open()
    d = fake_counter(tmp_path)
    enc = CounterEncoder(tmp_path)
    enc.open()
    (d / "count").write_text("12x\n")
    with pytest.raises(DeviceError, match="not an integer"):
        enc.read()
