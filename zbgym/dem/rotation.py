"""Rigid-body rotation helpers of the kernel's passes: a quaternion's matrix, the spin from the
angular momentum, the exact rotation of a quaternion by a spin over a step."""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def quat_to_matrix(q, b):
    """Rotation matrix of body b's unit quaternion q[b] = (w, x, y, z), as a 9-tuple in row
    order (scalars, so the hot loops allocate nothing). The helpers here take the whole array
    and an index, not a row view: a view is reference-counted, an atomic operation that the
    threads contend for (measured: the body update barely gained from a second thread)."""
    w, x, y, z = q[b, 0], q[b, 1], q[b, 2], q[b, 3]
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


@njit(cache=True, inline="always")
def world_omega(R, inv_i, L, b):
    """omega = R I^-1 R^T L of body b (angular momentum L[b] in the world frame, inertia
    inv_i[b] in the body frame)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    a0 = r00 * L[b, 0] + r10 * L[b, 1] + r20 * L[b, 2]
    a1 = r01 * L[b, 0] + r11 * L[b, 1] + r21 * L[b, 2]
    a2 = r02 * L[b, 0] + r12 * L[b, 1] + r22 * L[b, 2]
    b0 = inv_i[b, 0, 0] * a0 + inv_i[b, 0, 1] * a1 + inv_i[b, 0, 2] * a2
    b1 = inv_i[b, 1, 0] * a0 + inv_i[b, 1, 1] * a1 + inv_i[b, 1, 2] * a2
    b2 = inv_i[b, 2, 0] * a0 + inv_i[b, 2, 1] * a1 + inv_i[b, 2, 2] * a2
    return (r00 * b0 + r01 * b1 + r02 * b2,
            r10 * b0 + r11 * b1 + r12 * b2,
            r20 * b0 + r21 * b1 + r22 * b2)


@njit(cache=True, inline="always")
def rotate_quaternion(q, b, wx, wy, wz, dt):
    """q[b] <- exp(w dt / 2) q[b]: the exact rotation by the angle |w| dt about w (world frame)."""
    wm = math.sqrt(wx * wx + wy * wy + wz * wz)
    ang = wm * dt
    if ang == 0.0:
        return
    s = math.sin(0.5 * ang) / wm
    c = math.cos(0.5 * ang)
    rx, ry, rz = s * wx, s * wy, s * wz
    w, x, y, z = q[b, 0], q[b, 1], q[b, 2], q[b, 3]
    nw = c * w - rx * x - ry * y - rz * z
    nx = c * x + rx * w + ry * z - rz * y
    ny = c * y - rx * z + ry * w + rz * x
    nz = c * z + rx * y - ry * x + rz * w
    norm = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    q[b, 0], q[b, 1], q[b, 2], q[b, 3] = nw / norm, nx / norm, ny / norm, nz / norm
