"""The printed line pattern on the sheet (seed paper, section 2.2).

Sheet data, not plant code: the simulator's line sensors (plant.devices) cross these lines,
and the rig's estimator (estimation.lut, the line_velocity_estimator node) reads the same
nominal geometry (FIRST_LINE, N_LINES, NOMINAL_PITCH, LINE_THICKNESS) from here.

460 black lines, 0.3 mm thick, printed across the sheet; their spacing is irregular (a laser
printer's feed is not perfect), which is why the paper corrects the measured speed with a
look-up table of the line positions measured on a profile machine.

Coordinates: ``u`` is the distance along the sheet from its leading edge, in metres. A line
``i`` occupies ``[leading[i], leading[i] + thickness]``. The spacing between consecutive
leading edges is ``pitch * (1 + sigma_frac * n_i)`` with ``n_i`` i.i.d. standard normal
(seeded), so the position error accumulates along the sheet like a random walk, as a printer's
feed error does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

N_LINES = 460  # paper, section 2.2
LINE_THICKNESS = 0.3e-3  # m, paper, section 2.2
NOMINAL_PITCH = 0.6e-3  # m: 460 lines x 0.6 mm = 276 mm of the 294 mm sheet, 50 % duty
FIRST_LINE = 9.0e-3  # m, leading edge of line 0 from the sheet's leading edge (centres the pattern)
SIGMA_FRAC = 0.03  # spacing irregularity, fraction of the pitch (the printed pattern's measured irregularity: sigma = 3 %)


@dataclass(frozen=True)
class LinePattern:
    """True positions of the printed lines.

    Attributes:
        leading: m, leading edge of each line from the sheet's leading edge, increasing.
        thickness: m, thickness of every line along the feed direction.
    """

    leading: NDArray[np.float64]
    thickness: float = LINE_THICKNESS

    @property
    def n_lines(self) -> int:
        return int(self.leading.size)

    @property
    def trailing(self) -> NDArray[np.float64]:
        """m, trailing edge of each line from the sheet's leading edge."""
        return self.leading + self.thickness

    @property
    def nominal_pitch(self) -> float:
        """m, mean leading-edge spacing."""
        return float((self.leading[-1] - self.leading[0]) / (self.n_lines - 1))

    def nominal(self) -> LinePattern:
        """The pattern as designed (uniform pitch), i.e. what an uncorrected estimator assumes."""
        lead = self.leading[0] + self.nominal_pitch * np.arange(self.n_lines)
        return LinePattern(leading=lead, thickness=self.thickness)


def generate(
    seed: int = 0,
    n_lines: int = N_LINES,
    pitch: float = NOMINAL_PITCH,
    sigma_frac: float = SIGMA_FRAC,
    first: float = FIRST_LINE,
    thickness: float = LINE_THICKNESS,
) -> LinePattern:
    """A seeded irregular pattern. Spacing ``pitch * (1 + sigma_frac * N(0, 1))``, clipped so
    that a gap between lines never closes (at least 10 % of the pitch stays white)."""
    if n_lines < 2:
        raise ValueError(f"n_lines must be at least 2, got {n_lines}")
    if not pitch > thickness:
        raise ValueError(f"pitch ({pitch} m) must exceed the line thickness ({thickness} m)")
    if not 0.0 <= sigma_frac < 0.3:
        raise ValueError(f"sigma_frac must be in [0, 0.3), got {sigma_frac}")
    rng = np.random.default_rng(seed)
    spacing = pitch * (1.0 + sigma_frac * rng.standard_normal(n_lines - 1))
    spacing = np.maximum(spacing, thickness + 0.1 * pitch)
    leading = first + np.concatenate(([0.0], np.cumsum(spacing)))
    return LinePattern(leading=leading, thickness=thickness)
