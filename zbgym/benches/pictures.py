"""Pictures of bench results as RGB arrays (for `render_mode="rgb_array"`) or PNG files.

The repose picture is the one a user compares with the photograph: the pile's side view
(projected granules) with the fitted slope lines. The single-granule benches get a schematic
of their geometry with the simulated outcome.
"""
from __future__ import annotations

import math

import numpy as np


def _figure(width=6.4, height=3.2):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _to_array(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def repose_side_view(result, ax):
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    view = result.extra["views"][0]
    a = math.radians(view.azimuth_deg)
    p = result.positions
    u = -p[:, 0] * math.sin(a) + p[:, 1] * math.cos(a)
    radii = result.extra.get("radii", np.full(len(p), result.radius))
    ax.add_collection(PatchCollection([Circle((ui * 1e3, zi * 1e3), ri * 1e3) for ui, zi, ri in zip(u, p[:, 2], radii)],
                                      facecolor="0.25", edgecolor="none"))
    for sign, side in zip((-1, 1), view.sides):
        x = np.linspace(0, side.toe, 20) if math.isfinite(side.toe) else np.linspace(0, 0.1, 20)
        ax.plot(sign * x * 1e3, (side.intercept + side.slope * x) * 1e3, color="tab:red", lw=1.5)
    ax.axhline(0, color="tab:blue", lw=1)
    ax.set_aspect("equal")
    half = result.conditions["sheet_side_mm"] / 2
    ax.set_xlim(-half, half)
    ax.set_ylim(-2, max(10.0, float(np.nanmax(view.height)) * 1e3 * 1.3))
    ax.set_xlabel("mm")
    ax.set_title(f"angle of repose {result.value:.2f} deg (this view {view.angle_deg:.2f} deg)", fontsize=9)


def schematic(result, ax):
    """Geometry of a single-granule bench with its outcome."""
    name, v = result.bench, result.value
    c = result.conditions
    if name == "drop":
        h = c["drop_height_mm"]
        ax.bar(["release", "rebound"], [h, v], color=["0.6", "tab:red"])
        ax.set_ylabel("height of the lowest point (mm)")
    elif name == "slip":
        t = math.radians(v)
        L = c["plate_length_mm"]
        ax.plot([0, L * math.cos(t)], [0, L * math.sin(t)], color="tab:blue", lw=3)
        ax.plot([0, L], [0, 0], color="0.6", lw=1)
        ax.set_aspect("equal")
    elif name == "roll":
        b = math.radians(c["slope_angle_deg"])
        L = c["slope_length_mm"]
        ax.plot([-L * math.cos(b), 0, max(v, L) * 1.1], [L * math.sin(b), 0, 0], color="tab:blue", lw=2)
        ax.plot([v], [2.56], "o", color="tab:red")
        ax.set_xlabel("mm")
    ax.set_title(f"{name}: {result.observable} = {v:.3f}", fontsize=9)


def render(result) -> np.ndarray:
    """The bench's picture as an (H, W, 3) uint8 array."""
    fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    (repose_side_view if result.bench == "repose" else schematic)(result, ax)
    fig.tight_layout()
    return _to_array(fig)


def save_png(result, path) -> None:
    fig = _figure(8, 4)
    ax = fig.add_subplot(1, 1, 1)
    (repose_side_view if result.bench == "repose" else schematic)(result, ax)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
