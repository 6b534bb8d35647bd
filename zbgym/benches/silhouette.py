"""The angle of repose measured as the physical test measures it: from the pile's silhouette.

For each viewing azimuth the granules are projected onto the vertical plane facing the
camera; the silhouette's upper boundary is the envelope of the projected discs, sampled on a
0.1 mm grid. Each side of the pile (left and right of the centre) is fitted with a straight
line by weighted least squares over its slope section: weight 1 for boundary heights between
30 % and 70 % of the pile height, falling smoothly (smoothstep) to 0 at 5 % and 95 %, which
leaves out the rounded crest and the one-granule-thick toe. The angle of a side is
atan(|slope|); a view's angle is the mean of its two sides.

Why tapered, not a hard band: a pile of these granules is only 3-6 granules high, so its
boundary is a staircase of layers. A hard band (first 25-75 %) put its edges where they
could fall on a step, and one granule more on the crest (which sets the pile height, so the
band) moved whole steps in or out: the angle jumped between two values. Measured on `fast`
piles (12 packings at e_pp 0.4, mu_s_pp 0.62, mu_r_pp 0.06; 8 at two other points): the
hard 25-75 % band scattered 2.80 deg (s.d.) at one point and read 3.6 deg above every wider
band at another, while tapered and wider bands agreed within 0.6 deg and scattered
1.2-1.4 deg at all three. The tapered fit is a continuous function of the positions.

A pile no higher than two granules (a monolayer with a few granules on top) has no slope
section: each side's angle is then 0 (flat), flagged in SideFit.flat.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Fractions of the pile height: weight 0 below the first, 1 from the second to the third,
# 0 above the fourth (smoothstep between).
SLOPE_SECTION = (0.05, 0.30, 0.70, 0.95)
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
    """Upper envelope of discs (u_i, z_i, radius_i) sampled every `grid` metres (`radius`
    one number, or one per disc: component spheres of clumps, mixed sizes)."""
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), u_centres.shape)
    lo, hi = (u_centres - radius).min(), (u_centres + radius).max()
    u = np.arange(lo, hi + grid, grid)
    height = np.full(u.shape, -np.inf)
    idx = np.searchsorted(u, u_centres)
    half = int(math.ceil(radius.max() / grid)) + 1
    for k in range(-half, half + 1):  # vectorised over granules, looping over the disc width
        j = np.clip(idx + k, 0, len(u) - 1)
        du = u[j] - u_centres
        inside = np.abs(du) <= radius
        top = np.where(inside, z_centres + np.sqrt(np.maximum(radius**2 - du**2, 0.0)), -np.inf)
        np.maximum.at(height, j, top)
    height[~np.isfinite(height)] = np.nan
    return u, height


def _smoothstep(x, a, b):
    t = np.clip((x - a) / (b - a), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def slope_weights(h, pile_height):
    """Weight of each boundary sample in the line fit (0 where h is NaN)."""
    f = np.nan_to_num(h / pile_height, nan=-1.0)
    a, b, c, d = SLOPE_SECTION
    return _smoothstep(f, a, b) * (1.0 - _smoothstep(f, c, d))


def fit_side(u, h, pile_height, side):
    """Weighted least-squares line over one side's slope section."""
    w = slope_weights(h, pile_height)
    sel = (w > 0) & ((u < 0) if side < 0 else (u > 0))
    if sel.sum() < 5:
        raise ValueError("too few boundary points on the slope section to fit a line "
                         "(the pile is too small or too flat)")
    # polyfit weights multiply the residuals, so sqrt(w) weights the squares by w.
    slope, intercept = np.polyfit(np.abs(u[sel]), h[sel], 1, w=np.sqrt(w[sel]))
    toe = -intercept / slope if slope != 0 else math.inf
    return SideFit(math.degrees(math.atan(abs(slope))), float(slope), float(intercept), float(toe), int(sel.sum()))


def flat_side() -> SideFit:
    return SideFit(0.0, 0.0, 0.0, math.inf, 0, flat=True)


def measure(positions, radius, center=(0.0, 0.0), azimuths_deg=(0.0, 45.0, 90.0, 135.0), floor=0.0):
    """Views of the pile of spheres at `positions` (N, 3), radius one number or one per
    sphere, from each azimuth. A pile no higher than two typical diameters is flat."""
    p = np.asarray(positions, dtype=np.float64)
    x, y, z = p[:, 0] - center[0], p[:, 1] - center[1], p[:, 2] - floor
    views = []
    for az in azimuths_deg:
        a = math.radians(az)
        # The camera looks along (cos a, sin a); the image's horizontal axis is perpendicular.
        u_c = -x * math.sin(a) + y * math.cos(a)
        u, h = boundary(u_c, z, radius)
        pile_height = float(np.nanmax(h))
        if pile_height <= 4 * float(np.median(radius)):
            sides = (flat_side(), flat_side())
        else:
            sides = (fit_side(u, h, pile_height, -1), fit_side(u, h, pile_height, +1))
        views.append(View(az, u, h, sides))
    return views
