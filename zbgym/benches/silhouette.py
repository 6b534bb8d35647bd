"""The angle of repose measured as the physical test measures it: from the pile's silhouette.

For each viewing azimuth the granules are projected onto the vertical plane facing the
camera; the silhouette's upper boundary is the envelope of the projected discs, sampled on a
0.1 mm grid. Each side of the pile (left and right of the centre) is fitted with a straight
line over its slope section: boundary heights between 25 % and 75 % of the pile height, which
leaves out the rounded crest and the one-granule-thick toe. The angle of a side is
atan(|slope|); a view's angle is the mean of its two sides. A pile no higher than two
granules (a monolayer with a few granules on top) has no slope section: each side's angle is
then 0 (flat), flagged in SideFit.flat.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SLOPE_SECTION = (0.25, 0.75)  # fraction of the pile height fitted
GRID = 1e-4  # m, sampling of the boundary


@dataclass
class SideFit:
    angle_deg: float
    slope: float
    intercept: float  # height of the fitted line at the centre (m)
    toe: float  # distance from the centre where the line meets the sheet (m)
    n_points: int
    flat: bool = False


@dataclass
class View:
    azimuth_deg: float
    u: np.ndarray  # horizontal coordinate of the boundary samples (m)
    height: np.ndarray  # boundary height (m), NaN where no granule is seen
    sides: tuple  # (left SideFit, right SideFit)

    @property
    def angle_deg(self) -> float:
        return float(np.mean([s.angle_deg for s in self.sides]))


def boundary(u_centres, z_centres, radius, grid=GRID):
    """Upper envelope of discs (u_i, z_i, radius) sampled every `grid` metres."""
    lo, hi = u_centres.min() - radius, u_centres.max() + radius
    u = np.arange(lo, hi + grid, grid)
    height = np.full(u.shape, -np.inf)
    idx = np.searchsorted(u, u_centres)
    half = int(math.ceil(radius / grid)) + 1
    for k in range(-half, half + 1):  # vectorised over granules, looping over the disc width
        j = np.clip(idx + k, 0, len(u) - 1)
        du = u[j] - u_centres
        inside = np.abs(du) <= radius
        top = np.where(inside, z_centres + np.sqrt(np.maximum(radius**2 - du**2, 0.0)), -np.inf)
        np.maximum.at(height, j, top)
    height[~np.isfinite(height)] = np.nan
    return u, height


def fit_side(u, h, pile_height, side):
    """Least-squares line over one side's slope section."""
    lo, hi = SLOPE_SECTION[0] * pile_height, SLOPE_SECTION[1] * pile_height
    sel = np.isfinite(h) & (h >= lo) & (h <= hi) & ((u < 0) if side < 0 else (u > 0))
    if sel.sum() < 5:
        raise ValueError("too few boundary points on the slope section to fit a line "
                         "(the pile is too small or too flat)")
    slope, intercept = np.polyfit(np.abs(u[sel]), h[sel], 1)
    toe = -intercept / slope if slope != 0 else math.inf
    return SideFit(math.degrees(math.atan(abs(slope))), float(slope), float(intercept), float(toe), int(sel.sum()))


def flat_side() -> SideFit:
    return SideFit(0.0, 0.0, 0.0, math.inf, 0, flat=True)


def measure(positions, radius, center=(0.0, 0.0), azimuths_deg=(0.0, 45.0, 90.0, 135.0), floor=0.0):
    """Views of the pile of spheres at `positions` (N, 3) from each azimuth."""
    p = np.asarray(positions, dtype=np.float64)
    x, y, z = p[:, 0] - center[0], p[:, 1] - center[1], p[:, 2] - floor
    views = []
    for az in azimuths_deg:
        a = math.radians(az)
        # The camera looks along (cos a, sin a); the image's horizontal axis is perpendicular.
        u_c = -x * math.sin(a) + y * math.cos(a)
        u, h = boundary(u_c, z, radius)
        pile_height = float(np.nanmax(h))
        if pile_height <= 4 * radius:
            sides = (flat_side(), flat_side())
        else:
            sides = (fit_side(u, h, pile_height, -1), fit_side(u, h, pile_height, +1))
        views.append(View(az, u, h, sides))
    return views
