"""Load-cell ADC readings from the Linux IIO subsystem (sysfs), as the HX711 driver exposes them.

Layout used (Documentation/ABI/testing/sysfs-bus-iio, drivers/iio/adc/hx711.c)::

    <root>/iio:device<D>/in_voltage<C>_raw    signed counts (24-bit for the HX711)
    <root>/iio:device<D>/in_voltage<C>_scale  mV/count, per channel, or
    <root>/iio:device<D>/in_voltage_scale     mV/count, shared by the channels (HX711)

The default root is /sys/bus/iio/devices. The HX711's channel 0 is input A (gain 128 or 64),
channel 1 is input B (gain 32); its scale file changes when the gain does, which is why the
reading returns the scale with the counts (see mts_core.devices.load_cell).
"""

from __future__ import annotations

from pathlib import Path

from mts_core.devices.sysfs import DeviceError, read_float, read_int


class IioAdc:
    """One voltage channel of one IIO device, read on demand."""

    def __init__(self, root: str | Path = "/sys/bus/iio/devices", device: int = 0, channel: int = 0) -> None:
        self.dev_dir = Path(root) / f"iio:device{device}"
        self.raw_path = self.dev_dir / f"in_voltage{channel}_raw"
        self.scale_path: Path | None = None
        self._channel = channel

    def open(self) -> None:
        if not self.raw_path.is_file():
            raise DeviceError(f"no IIO channel at {self.raw_path}")
        for name in (f"in_voltage{self._channel}_scale", "in_voltage_scale"):
            p = self.dev_dir / name
            if p.is_file():
                self.scale_path = p
                break
        else:
            raise DeviceError(f"no in_voltage{self._channel}_scale or in_voltage_scale in {self.dev_dir}")
        self.read()

    def close(self) -> None:
        self.scale_path = None

    def read(self) -> tuple[int, float]:
        """(counts, mV/count) of one conversion. The HX711 driver blocks until it is ready."""
        if self.scale_path is None:
            raise DeviceError(f"{self.raw_path} is not open")
        raw = read_int(self.raw_path)
        scale = read_float(self.scale_path)
        if not scale > 0.0:
            raise DeviceError(f"{self.scale_path} holds {scale}: an ADC scale must be > 0 mV/count")
        return raw, scale
