"""The contact law, one small numba function per sub-model (SPEC section 2).

normal: Hertz; damping: EDEM's restitution-based dashpot; tangential: Mindlin no-slip with
Coulomb cap; rolling: type A (constant directional torque) or type C (elastic-plastic
spring-dashpot, Ai et al. 2011). `contact_force` composes them for one contact; sphere-sphere
and sphere-wall contacts both call it, so the law exists once.

History layout, one row of 6 floats per contact: [0:3] accumulated tangential displacement,
[3:6] rolling spring torque (type C only).
"""
from __future__ import annotations

import math

from numba import njit

ROLLING_NONE = 0
ROLLING_A = 1
ROLLING_C = 2
ROLLING_MODELS = {"none": ROLLING_NONE, "A": ROLLING_A, "C": ROLLING_C}

_TWO_SQRT_5_6 = 2.0 * math.sqrt(5.0 / 6.0)
_TINY = 1e-300


@njit(cache=True, inline="always")
def hertz_normal(e_star, r_eff, delta):
    """Elastic normal force 4/3 E* sqrt(R*) delta^1.5 and normal stiffness S_n = 2 E* sqrt(R* delta)."""
    a = math.sqrt(r_eff * delta)
    return 4.0 / 3.0 * e_star * a * delta, 2.0 * e_star * a


@njit(cache=True, inline="always")
def dashpot_coefficient(beta, stiffness, m_eff):
    """EDEM's damping coefficient -2 sqrt(5/6) beta sqrt(S m*) (>= 0 because beta <= 0)."""
    return -_TWO_SQRT_5_6 * beta * math.sqrt(stiffness * m_eff)


@njit(cache=True, inline="always")
def mindlin_tangential(hist, k, nx, ny, nz, vtx, vty, vtz, s_t, c_t, f_cap, dt):
    """Mindlin no-slip spring + dashpot with a Coulomb cap; updates the displacement history.

    The stored displacement is first turned into the current tangent plane (keeping its
    length), then grown by v_t dt. If the total tangential force exceeds the cap, it is
    scaled onto the cap and the spring is reset to what gives exactly that force.
    """
    hx = hist[k, 0]
    hy = hist[k, 1]
    hz = hist[k, 2]
    hn = hx * nx + hy * ny + hz * nz
    if hn != 0.0:
        mag0 = math.sqrt(hx * hx + hy * hy + hz * hz)
        hx -= hn * nx
        hy -= hn * ny
        hz -= hn * nz
        mag1 = math.sqrt(hx * hx + hy * hy + hz * hz)
        if mag1 > _TINY:
            s = mag0 / mag1
            hx *= s
            hy *= s
            hz *= s
    hx += vtx * dt
    hy += vty * dt
    hz += vtz * dt
    fx = -s_t * hx - c_t * vtx
    fy = -s_t * hy - c_t * vty
    fz = -s_t * hz - c_t * vtz
    fmag = math.sqrt(fx * fx + fy * fy + fz * fz)
    if fmag > f_cap:
        if fmag > _TINY:
            s = f_cap / fmag
            fx *= s
            fy *= s
            fz *= s
        else:
            fx = 0.0
            fy = 0.0
            fz = 0.0
        if s_t > 0.0:
            hx = -(fx + c_t * vtx) / s_t
            hy = -(fy + c_t * vty) / s_t
            hz = -(fz + c_t * vtz) / s_t
    hist[k, 0] = hx
    hist[k, 1] = hy
    hist[k, 2] = hz
    return fx, fy, fz


@njit(cache=True, inline="always")
def rolling_type_a(wx, wy, wz, mu_r, fn_abs, arm, inv_i_sum, dt):
    """Constant directional torque -mu_r |F_n| R_i w_hat, limited so it cannot reverse the
    relative spin within one step (|dw| = |tau| (1/I_i + 1/I_j) dt <= |w|)."""
    wmag = math.sqrt(wx * wx + wy * wy + wz * wz)
    if wmag <= _TINY or mu_r <= 0.0:
        return 0.0, 0.0, 0.0
    tau = mu_r * fn_abs * arm
    if dt > 0.0:
        tau_stop = wmag / (inv_i_sum * dt)
        if tau > tau_stop:
            tau = tau_stop
    s = -tau / wmag
    return s * wx, s * wy, s * wz


@njit(cache=True, inline="always")
def rolling_type_c(hist, k, nx, ny, nz, wx, wy, wz, mu_r, fn_abs, r_eff, s_n, inv_ir, eta_r, dt):
    """Elastic-plastic spring-dashpot rolling resistance as LIGGGHTS codes Ai et al. (2011).

    k_r = 2.25 S_n mu_r^2 R*^2; the spring torque grows by -k_r w_roll dt and is capped at
    mu_r R* |F_n|; the viscous part 2 eta sqrt(I_r k_r) acts only below the cap. Only the
    rolling part of the relative spin (tangent to the contact plane) is resisted.
    """
    wn = wx * nx + wy * ny + wz * nz
    rx = wx - wn * nx
    ry = wy - wn * ny
    rz = wz - wn * nz
    mx = hist[k, 3]
    my = hist[k, 4]
    mz = hist[k, 5]
    # Keep the stored torque in the current contact plane, as with the tangential spring.
    mn = mx * nx + my * ny + mz * nz
    if mn != 0.0:
        mag0 = math.sqrt(mx * mx + my * my + mz * mz)
        mx -= mn * nx
        my -= mn * ny
        mz -= mn * nz
        mag1 = math.sqrt(mx * mx + my * my + mz * mz)
        if mag1 > _TINY:
            s = mag0 / mag1
            mx *= s
            my *= s
            mz *= s
    k_r = 2.25 * s_n * mu_r * mu_r * r_eff * r_eff
    mx -= k_r * rx * dt
    my -= k_r * ry * dt
    mz -= k_r * rz * dt
    m_cap = mu_r * r_eff * fn_abs
    mmag = math.sqrt(mx * mx + my * my + mz * mz)
    if mmag > m_cap:
        s = m_cap / mmag if mmag > _TINY else 0.0
        mx *= s
        my *= s
        mz *= s
        hist[k, 3] = mx
        hist[k, 4] = my
        hist[k, 5] = mz
        return mx, my, mz
    hist[k, 3] = mx
    hist[k, 4] = my
    hist[k, 5] = mz
    c_r = 2.0 * eta_r * math.sqrt(k_r / inv_ir) if inv_ir > 0.0 else 0.0
    return mx - c_r * rx, my - c_r * ry, mz - c_r * rz


@njit(cache=True)
def contact_force(hist, k, nx, ny, nz, delta, vx, vy, vz, wx, wy, wz,
                  r_eff, m_eff, arm, inv_i_sum, inv_ir,
                  e_star, g_star, beta, mu_s, mu_r,
                  rolling_model, eta_r, clamp_normal, dt):
    """Force and torques of one contact on body i.

    n points from j (or the wall) to i; v is the velocity of i relative to j at the contact
    point, w the relative angular velocity; arm is the distance from i's centre to the
    contact point. Returns (F on i: normal + tangential; the tangential part alone, whose
    moment the caller takes about each centre; the rolling torque on i).
    """
    f_el, s_n = hertz_normal(e_star, r_eff, delta)
    vn = vx * nx + vy * ny + vz * nz
    fn = f_el - dashpot_coefficient(beta, s_n, m_eff) * vn
    if clamp_normal and fn < 0.0:
        fn = 0.0
    fn_abs = abs(fn)

    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    s_t = 8.0 * g_star * math.sqrt(r_eff * delta)
    c_t = dashpot_coefficient(beta, s_t, m_eff)
    ftx, fty, ftz = mindlin_tangential(hist, k, nx, ny, nz, vtx, vty, vtz, s_t, c_t, mu_s * fn_abs, dt)

    if rolling_model == ROLLING_A:
        mx, my, mz = rolling_type_a(wx, wy, wz, mu_r, fn_abs, arm, inv_i_sum, dt)
    elif rolling_model == ROLLING_C:
        mx, my, mz = rolling_type_c(hist, k, nx, ny, nz, wx, wy, wz, mu_r, fn_abs, r_eff, s_n,
                                    inv_ir, eta_r, dt)
    else:
        mx, my, mz = 0.0, 0.0, 0.0
    return (fn * nx + ftx, fn * ny + fty, fn * nz + ftz, ftx, fty, ftz, mx, my, mz)
