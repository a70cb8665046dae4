"""A rule base's output surface (the paper's Fig. 12): its first output over a grid of two
inputs, the other inputs held at 0, and the figure of it. Used by ``mts fuzzy surface`` and
``mts paper``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass
class Surface:
    """``z[i, j]``: the first output at ``y[i]``, ``x[j]`` (the inputs' units, before gains)."""

    x_name: str
    y_name: str
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    z: NDArray[np.float64]
    held: list[str]  # the inputs held at 0


def surface(
    model: Any, evaluate: Any, x_name: str | None = None, y_name: str | None = None, grid: int = 41
) -> Surface:
    """The output surface of ``model`` (a loaded rule base) through ``evaluate`` (its
    evaluator: ``evaluate(inputs) -> (outputs, no_fire)``) over ``grid`` x ``grid`` points of
    the inputs ``x_name`` and ``y_name`` (default: the first two) across their ranges.
    ValueError naming an input the rule base does not have."""
    names = model.input_names
    xn = x_name or names[0]
    yn = y_name or (names[1] if len(names) > 1 else names[0])
    for n in (xn, yn):
        if n not in names:
            raise ValueError(f"{n!r} is not an input of {model.name} ({', '.join(names)})")
    if grid < 2:
        raise ValueError(f"grid {grid}: needs at least 2 points per axis")
    xi, yi = names.index(xn), names.index(yn)
    vx, vy = model.inputs[xi], model.inputs[yi]
    gx = np.linspace(vx.lo / vx.gain, vx.hi / vx.gain, grid)
    gy = np.linspace(vy.lo / vy.gain, vy.hi / vy.gain, grid)
    z = np.empty((grid, grid))
    base = [0.0] * len(names)
    for i, yv in enumerate(gy):
        for j, xv in enumerate(gx):
            x = list(base)
            x[xi] = float(xv)
            x[yi] = float(yv)
            z[i, j] = evaluate(x)[0][0]
    return Surface(xn, yn, gx, gy, z, [n for n in names if n not in (xn, yn)])


def plot_surface(model: Any, s: Surface, out: Path | str) -> None:
    """The 3-D figure of ``s`` written to ``out`` (png, svg, pdf)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = {v.name: v.unit for v in model.inputs}
    out_v = model.outputs[0]
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(111, projection="3d")
    gx, gy = np.meshgrid(s.x, s.y)
    ax.plot_surface(gx, gy, s.z, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel(f"{s.x_name} ({units[s.x_name]})")
    ax.set_ylabel(f"{s.y_name} ({units[s.y_name]})")
    ax.set_zlabel(f"{out_v.name} ({out_v.unit})")
    ax.set_title(f"{model.name}: output surface" + (f" ({', '.join(s.held)} = 0)" if s.held else ""))
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
