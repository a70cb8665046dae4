"""IIO sysfs load-cell backend (HX711 layout) against a fake /sys/bus/iio tree."""

from __future__ import annotations

from pathlib import Path

import pytest
from mts_core.devices.iio_sysfs import IioAdc
from mts_core.devices.load_cell import CellCalibration, tare
from mts_core.devices.sysfs import DeviceError


def fake_hx711(root: Path, device: int, raw: int, scale: float, shared: bool = True) -> Path:
    d = root / f"iio:device{device}"
    d.mkdir(parents=True)
    (d / "name").write_text("hx711\n")
    (d / "in_voltage0_raw").write_text(f"{raw}\n")
    (d / "in_voltage1_raw").write_text("0\n")
    (d / ("in_voltage_scale" if shared else "in_voltage0_scale")).write_text(f"{scale:.9f}\n")
    return d


def test_raw_and_scale_are_read_from_the_hx711_files(tmp_path):
    fake_hx711(tmp_path, 0, -123456, 0.000152590)
    adc = IioAdc(tmp_path, 0, 0)
    adc.open()
    assert adc.read() == (-123456, pytest.approx(0.000152590))
    fake_hx711(tmp_path, 1, 42, 0.0003, shared=False)
    adc1 = IioAdc(tmp_path, 1, 0)
    adc1.open()
    assert adc1.read() == (42, pytest.approx(0.0003))


def test_iio_raw_and_scale_to_newtons(tmp_path):
    d = fake_hx711(tmp_path, 0, 150_000, 0.000152590)
    adc = IioAdc(tmp_path, 0, 0)
    adc.open()
    cal = CellCalibration(offset=50_000.0, scale=2.0e-6, adc_scale=0.000152590)
    raw, scale = adc.read()
    # (150000 - 50000) counts x 2e-6 N/count = 0.2 N
    assert cal.force(raw, scale) == pytest.approx(0.2, rel=1e-12)
    # the HX711 gain halved (128 -> 64): half the counts at twice the mV/count, same force
    (d / "in_voltage0_raw").write_text("75000\n")
    (d / "in_voltage_scale").write_text(f"{2 * 0.000152590:.9f}\n")
    raw, scale = adc.read()
    assert cal.force(raw, scale) == pytest.approx(0.2, rel=1e-9)


def test_tare_on_iio_records_the_reference_scale(tmp_path):
    cal = tare(CellCalibration(offset=0.0, scale=1e-6, adc_scale=None), 1000.0, adc_scale=0.0002)
    assert (cal.offset, cal.adc_scale) == (1000.0, 0.0002)
    # a later tare at another gain is referred to the recorded scale
    cal2 = tare(cal, 250.0, adc_scale=0.0008)
    assert (cal2.offset, cal2.adc_scale) == (1000.0, 0.0002)


def test_missing_channel_or_scale_is_a_clear_error(tmp_path):
    with pytest.raises(DeviceError, match=r"no IIO channel at .*iio:device2/in_voltage0_raw"):
        IioAdc(tmp_path, 2).open()
    d = tmp_path / "iio:device3"
    d.mkdir()
    (d / "in_voltage0_raw").write_text("1\n")
    with pytest.raises(DeviceError, match="in_voltage_scale"):
        IioAdc(tmp_path, 3).open()
