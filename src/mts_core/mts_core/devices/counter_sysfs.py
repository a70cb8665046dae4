"""Quadrature encoder counts from the Linux counter subsystem (sysfs).

Layout used (Documentation/ABI/testing/sysfs-bus-counter)::

    <root>/counter<D>/count<K>/count     current count, unsigned decimal
    <root>/counter<D>/count<K>/function  "quadrature x4" (checked, set if writable)
    <root>/counter<D>/count<K>/ceiling   optional: highest value before the count wraps to 0

The default root is /sys/bus/counter/devices. The register wraps modulo ``ceiling + 1`` when
the device exposes a ceiling (e.g. 65535 for a 16-bit timer), modulo 2^32 otherwise.
"""

from __future__ import annotations

from pathlib import Path

from mts_core.devices.encoder import COUNT_MODULUS
from mts_core.devices.sysfs import DeviceError, read_int, read_text, write_text

QUADRATURE_X4 = "quadrature x4"


class CounterEncoder:
    """One count of one counter device, read on demand."""

    def __init__(
        self, root: str | Path = "/sys/bus/counter/devices", device: int = 0, count: int = 0
    ) -> None:
        self.count_dir = Path(root) / f"counter{device}" / f"count{count}"
        self.count_path = self.count_dir / "count"
        self.modulus = COUNT_MODULUS
        self._open = False

    def open(self) -> None:
        """Check the count exists, select quadrature x4, and learn the wrap modulus."""
        if not self.count_path.is_file():
            raise DeviceError(f"no counter count at {self.count_path}")
        function = self.count_dir / "function"
        if function.exists():
            current = read_text(function)
            if current != QUADRATURE_X4:
                write_text(function, QUADRATURE_X4)
                if read_text(function) != QUADRATURE_X4:
                    raise DeviceError(f"{function} is {current!r} and refused {QUADRATURE_X4!r}")
        ceiling = self.count_dir / "ceiling"
        if ceiling.exists():
            c = read_int(ceiling)
            if c <= 0:
                raise DeviceError(f"{ceiling} holds {c}: a counter ceiling must be > 0")
            self.modulus = c + 1
        read_int(self.count_path)
        self._open = True

    def close(self) -> None:
        self._open = False

    def read(self) -> int:
        """The current count (may be negative or out of range if the device misbehaves:
        the caller validates)."""
        if not self._open:
            raise DeviceError(f"{self.count_path} is not open")
        return read_int(self.count_path)
