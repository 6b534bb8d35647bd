"""The contact law, one small numba function per sub-model (docs/study.md; the catalogue
and its tables are in model.py).

normal: Hertz or JKR; damping: EDEM's restitution-based dashpot or the speed-dependent power
dashpot; tangential: Mindlin no-slip with Coulomb cap; rolling: type A (constant directional
torque) or type C (elastic-plastic spring-dashpot, Ai et al. 2011). `contact_force` composes
the sub-models the model table names for one contact; sphere-sphere and sphere-wall contacts
both call it, so the law exists once. A contact's history travels as a tuple of
HISTORY_LENGTH scalars (tangential displacement, rolling torque, JKR root), which the kernel
reads from and writes back to its own columns of the history row (offsets in the model
table): an array handed to an inlined function is reference-counted, an atomic operation,
on every contact.
"""
from __future__ import annotations

import math

from numba import njit

from .model import (COLUMNS, C_BETA, C_DAMP_D_REF, C_DAMP_EXP, C_E_STAR, C_G_STAR, C_MU_R, C_MU_S,
                    C_ROLL_DAMP, C_V_REF, C_WORK_ADH, DAMPING_POWER, DAMPING_RESTITUTION, M_CLAMP, M_DAMPING,
                    M_NORMAL, M_ROLLING, NORMAL_HERTZ, NORMAL_JKR,
                    ROLLING_A, ROLLING_C, ROLLING_NONE, TANGENTIAL_MINDLIN)

_TWO_SQRT_5_6 = 2.0 * math.sqrt(5.0 / 6.0)
_TINY = 1e-300


@njit(cache=True, inline="always")
def hertz_normal(e_star, r_eff, delta):
    """Elastic normal force 4/3 E* sqrt(R*) delta^1.5, normal stiffness S_n = 2 E* sqrt(R* delta)
    and the contact radius a = sqrt(R* delta)."""
    a = math.sqrt(r_eff * delta)
    return 4.0 / 3.0 * e_star * a * delta, 2.0 * e_star * a, a


@njit(cache=True)  # not inlined: keeps the common path small
def jkr_normal(e_star, r_eff, delta, gamma, x_prev=0.0):
    """JKR: contact radius a on the stable branch of delta = a^2/R* - sqrt(2 pi Gamma a / E*),
    elastic force 4 E* a^3 / (3 R*) - sqrt(8 pi Gamma E* a^3), stiffness 2 E* a; returns
    (force, stiffness, a, sqrt(a)).

    With x = sqrt(a) the overlap is the convex quartic x^4 / R* - c x - delta. Newton's method
    converges onto its largest root from any point right of the quartic's minimum: from
    x_prev, the root of the contact's previous step (the quartic's slope there does not depend
    on delta, so it stays positive), the first step lands right of the new root and the rest
    descend onto it: 3 iterations from step to step instead of 7 from a cold start, with one
    division each (1 / R* formed once), 34 against 66 ns per solve (docs/engine.md). A new
    contact (x_prev 0) starts where the quartic is positive.
    """
    c = math.sqrt(2.0 * math.pi * gamma / e_star)
    inv_r = 1.0 / r_eff
    if x_prev > 0.0:
        x = x_prev
    else:
        x = (r_eff * abs(delta)) ** 0.25 + (c * r_eff) ** (1.0 / 3.0)
    for _ in range(100):
        x3 = x * x * x
        step = (x3 * x * inv_r - c * x - delta) / (4.0 * x3 * inv_r - c)
        x -= step
        if abs(step) <= 1e-14 * x:
            break
    a = x * x
    a3 = a * a * a
    return 4.0 * e_star * a3 / (3.0 * r_eff) - math.sqrt(8.0 * math.pi * gamma * e_star * a3), 2.0 * e_star * a, a, x


@njit(cache=True)  # not inlined: keeps the common path small
def jkr_break_overlap(e_star, r_eff, gamma):
    """The negative overlap where a JKR contact ends (displacement control)."""
    c = math.sqrt(2.0 * math.pi * gamma / e_star)
    return -0.75 * c * (c * r_eff / 4.0) ** (1.0 / 3.0)


# The history tuple: tangential displacement (3), rolling type C torque (3), JKR's sqrt(a) (its
# "made" flag: > 0 once made).
HISTORY_LENGTH = 7


assert len(COLUMNS) == 11, "pair_coefficients below unpacks exactly len(COLUMNS) columns"


@njit(cache=True, inline="always")
def pair_coefficients(coef, ma, mb):
    """The coefficient row of materials (ma, mb) as a tuple (model.COLUMNS), passed by value."""
    return (coef[ma, mb, 0], coef[ma, mb, 1], coef[ma, mb, 2], coef[ma, mb, 3], coef[ma, mb, 4],
            coef[ma, mb, 5], coef[ma, mb, 6], coef[ma, mb, 7], coef[ma, mb, 8], coef[ma, mb, 9],
            coef[ma, mb, 10])


@njit(cache=True)  # not inlined: keeps the common path small
def jkr_holds(made, model, cf, r_eff, delta):
    """Whether a contact at zero or negative overlap still acts: only a JKR contact made
    before (`made`, its history's sqrt(a), > 0) and not yet pulled past its breaking overlap (the
    kernel asks this, not just delta > 0, before it drops a contact)."""
    if model[M_NORMAL] != NORMAL_JKR or made <= 0.0:
        return False
    gamma = cf[C_WORK_ADH]
    return gamma > 0.0 and delta > jkr_break_overlap(cf[C_E_STAR], r_eff, gamma)


@njit(cache=True)  # not inlined: keeps the common path small
def power_dashpot(e_star, r_eff, m_eff, a, n, d_ref, v_ref):
    """C delta^n, with C such that an impact at v_ref has the pair's restitution (model.py:
    D_ref = C d0^(n+1) / (m* v_ref), d0 = (m* v_ref^2 / k)^(2/5), k = 4/3 E* sqrt(R*))."""
    k = 4.0 / 3.0 * e_star * math.sqrt(r_eff)
    d0 = (m_eff * v_ref * v_ref / k) ** 0.4
    return d_ref * m_eff * v_ref / d0 ** (n + 1.0) * (a * a / r_eff) ** n


@njit(cache=True, inline="always")
def dashpot_coefficient(beta, stiffness, m_eff):
    """EDEM's damping coefficient -2 sqrt(5/6) beta sqrt(S m*) (>= 0 because beta <= 0)."""
    return -_TWO_SQRT_5_6 * beta * math.sqrt(stiffness * m_eff)


@njit(cache=True, inline="always", error_model="numpy")  # divides in cases not selected
def mindlin_tangential(hx, hy, hz, nx, ny, nz, vtx, vty, vtz, s_t, c_t, f_cap, dt):
    """Mindlin no-slip spring + dashpot with a Coulomb cap, from the stored displacement h;
    returns the force and the new displacement.

    The stored displacement is first turned into the current tangent plane (keeping its
    length), then grown by v_t dt. If the total tangential force exceeds the cap, it is
    scaled onto the cap and the spring is reset to what gives exactly that force.

    Written without branches (each case computed, the result selected) so that a loop over a
    chunk of contacts vectorises (common_law_chunk); the selected values are those the
    branches would compute, so the bits are the same.
    """
    hn = hx * nx + hy * ny + hz * nz
    mag0 = math.sqrt(hx * hx + hy * hy + hz * hz)
    px = hx - hn * nx
    py = hy - hn * ny
    pz = hz - hn * nz
    mag1 = math.sqrt(px * px + py * py + pz * pz)
    s = mag0 / mag1
    turn = hn != 0.0
    keep = mag1 > _TINY
    hx = ((px * s) if keep else px) if turn else hx
    hy = ((py * s) if keep else py) if turn else hy
    hz = ((pz * s) if keep else pz) if turn else hz
    hx += vtx * dt
    hy += vty * dt
    hz += vtz * dt
    fx = -s_t * hx - c_t * vtx
    fy = -s_t * hy - c_t * vty
    fz = -s_t * hz - c_t * vtz
    fmag = math.sqrt(fx * fx + fy * fy + fz * fz)
    capped = fmag > f_cap
    s = f_cap / fmag
    some = fmag > _TINY
    fx = ((fx * s) if some else 0.0) if capped else fx
    fy = ((fy * s) if some else 0.0) if capped else fy
    fz = ((fz * s) if some else 0.0) if capped else fz
    reset = capped and s_t > 0.0
    hx = (-(fx + c_t * vtx) / s_t) if reset else hx
    hy = (-(fy + c_t * vty) / s_t) if reset else hy
    hz = (-(fz + c_t * vtz) / s_t) if reset else hz
    return fx, fy, fz, hx, hy, hz


@njit(cache=True, inline="always", error_model="numpy")  # divides in cases not selected
def rolling_type_a(wx, wy, wz, mu_r, fn_abs, arm, inv_i_sum, dt):
    """Constant directional torque -mu_r |F_n| R_i w_hat, limited so it cannot reverse the
    relative spin within one step (|dw| = |tau| (1/I_i + 1/I_j) dt <= |w|). Without branches,
    as mindlin_tangential."""
    wmag = math.sqrt(wx * wx + wy * wy + wz * wz)
    tau = mu_r * fn_abs * arm
    tau_stop = wmag / (inv_i_sum * dt)
    tau = tau_stop if (dt > 0.0 and tau > tau_stop) else tau
    s = -tau / wmag
    on = not (wmag <= _TINY or mu_r <= 0.0)  # as written, so that a NaN spin stays NaN
    return (s * wx) if on else 0.0, (s * wy) if on else 0.0, (s * wz) if on else 0.0


@njit(cache=True, inline="always")
def rolling_type_c(mx, my, mz, nx, ny, nz, wx, wy, wz, mu_r, fn_abs, r_eff, s_n, inv_ir, eta_r, dt):
    """Elastic-plastic spring-dashpot rolling resistance as LIGGGHTS codes Ai et al. (2011),
    from the stored spring torque m; returns the torque and the new spring torque.

    k_r = 2.25 S_n mu_r^2 R*^2; the spring torque grows by -k_r w_roll dt and is capped at
    mu_r R* |F_n|; the viscous part 2 eta sqrt(I_r k_r) acts only below the cap. Only the
    rolling part of the relative spin (tangent to the contact plane) is resisted.
    """
    wn = wx * nx + wy * ny + wz * nz
    rx = wx - wn * nx
    ry = wy - wn * ny
    rz = wz - wn * nz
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
        return mx, my, mz, mx, my, mz
    c_r = 2.0 * eta_r * math.sqrt(k_r / inv_ir) if inv_ir > 0.0 else 0.0
    return mx - c_r * rx, my - c_r * ry, mz - c_r * rz, mx, my, mz


# The codes contact_force has a branch for, per slot: Simulation refuses a law with a declared
# sub-model (model.SUB_MODELS) missing here, so no law is ever computed as another one. (A
# branch per slot that returned NaN for an unknown code cost a lone granule's step 75 ns of
# 160: these checks run once, at set-up.)
KERNEL_CODES = {"normal": (NORMAL_HERTZ, NORMAL_JKR), "damping": (DAMPING_RESTITUTION, DAMPING_POWER),
                "tangential": (TANGENTIAL_MINDLIN,), "rolling": (ROLLING_NONE, ROLLING_A, ROLLING_C)}


def check_law(law) -> None:
    """Refuse a law whose sub-model has no branch in contact_force, naming it."""
    for slot, codes in KERNEL_CODES.items():
        sm = law.sub_model(slot)
        if sm.code not in codes:
            raise ValueError(f"{slot} sub-model {getattr(law, slot)!r} (code {sm.code}) has no branch in "
                             "zbgym.dem.contact.contact_force; add its function and branch there")


@njit(cache=True, inline="always", error_model="numpy")  # divides in cases not selected
def contact_force(h, model, cf, nx, ny, nz, delta, vx, vy, vz, wx, wy, wz,
                  r_eff, m_eff, arm, inv_i_sum, inv_ir, dt):
    """Force and torques of one contact on body i, with the sub-models `model` names, the
    coefficients `cf` of the two materials (`pair_coefficients`) and the contact's history
    tuple h (HISTORY_LENGTH).

    n points from j (or the wall) to i; v is the velocity of i relative to j at the contact
    point, w the relative angular velocity; arm is the distance from i's centre to the
    contact point. Returns, flat: F on i (normal + tangential); the tangential part alone,
    whose moment the caller takes about each centre; the rolling torque on i; the new history.
    """
    e_star = cf[C_E_STAR]
    gamma = cf[C_WORK_ADH]
    if model[M_NORMAL] == NORMAL_JKR:
        f_el, s_n, a, x = jkr_normal(e_star, r_eff, delta, gamma, h[6])
    else:
        f_el, s_n, a = hertz_normal(e_star, r_eff, delta)
        x = 0.0
    s_t = 8.0 * cf[C_G_STAR] * a
    vn = vx * nx + vy * ny + vz * nz
    if model[M_DAMPING] == DAMPING_POWER:
        c_n = power_dashpot(e_star, r_eff, m_eff, a, cf[C_DAMP_EXP],
                            cf[C_DAMP_D_REF], cf[C_V_REF])
        # Tangential dashpot in EDEM's proportion to the normal one, sqrt(S_t / S_n).
        c_t = c_n * math.sqrt(s_t / s_n) if s_n > 0.0 else 0.0
    else:
        beta = cf[C_BETA]
        c_n = dashpot_coefficient(beta, s_n, m_eff)
        c_t = dashpot_coefficient(beta, s_t, m_eff)
    fn = f_el - c_n * vn
    if model[M_CLAMP] and fn < 0.0:
        fn = 0.0
    if model[M_NORMAL] == NORMAL_JKR:
        # Friction and rolling caps from F_el + 2 F_pull-off, as LAMMPS's jkr (Thornton).
        fn_abs = abs(f_el + 3.0 * math.pi * gamma * r_eff)
    else:
        fn_abs = abs(fn)

    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    ftx, fty, ftz, hx, hy, hz = mindlin_tangential(h[0], h[1], h[2], nx, ny, nz, vtx, vty, vtz,
                                                   s_t, c_t, cf[C_MU_S] * fn_abs, dt)

    rolling = model[M_ROLLING]
    sx, sy, sz = h[3], h[4], h[5]
    if rolling == ROLLING_A:
        mx, my, mz = rolling_type_a(wx, wy, wz, cf[C_MU_R], fn_abs, arm, inv_i_sum, dt)
    elif rolling == ROLLING_C:
        mx, my, mz, sx, sy, sz = rolling_type_c(sx, sy, sz, nx, ny, nz, wx, wy, wz,
                                                cf[C_MU_R], fn_abs, r_eff, s_n, inv_ir,
                                                cf[C_ROLL_DAMP], dt)
    else:
        mx, my, mz = 0.0, 0.0, 0.0
    # JKR's history: sqrt(a), the next step's start (jkr_normal) and the "made" flag (> 0).
    made = x
    return (fn * nx + ftx, fn * ny + fty, fn * nz + ftz, ftx, fty, ftz, mx, my, mz,
            hx, hy, hz, sx, sy, sz, made)


@njit(cache=True, inline="always")
def pair_kinematics(dx, dy, dz, d2, ri, rj, vix, viy, viz, vjx, vjy, vjz, wix, wiy, wiz, wjx, wjy, wjz):
    """The contact of spheres i and j from their centres' difference d = x_i - x_j (|d|^2 =
    d2), radii, velocities and their bodies' spins: the unit normal n (from j to i), the
    overlap, each centre's distance from the contact point, and the velocity of i relative to
    j at that point (i's point at -arm_i n, j's at +arm_j n)."""
    dist = math.sqrt(d2)
    nx, ny, nz = dx / dist, dy / dist, dz / dist
    delta = (ri + rj) - dist
    arm_i = ri - 0.5 * delta
    arm_j = rj - 0.5 * delta
    vx = (vix - arm_i * (wiy * nz - wiz * ny)) - (vjx + arm_j * (wjy * nz - wjz * ny))
    vy = (viy - arm_i * (wiz * nx - wix * nz)) - (vjy + arm_j * (wjz * nx - wjx * nz))
    vz = (viz - arm_i * (wix * ny - wiy * nx)) - (vjz + arm_j * (wjx * ny - wjy * nx))
    return nx, ny, nz, delta, arm_i, arm_j, vx, vy, vz


@njit(cache=True, inline="always")
def pair_torques(nx, ny, nz, tx, ty, tz, mx, my, mz, arm_i, arm_j):
    """The torques of a sphere-sphere contact on i and on j: the tangential force t's moment
    about each centre (i's contact point at -arm_i n, j's at +arm_j n) plus and minus the
    rolling torque m."""
    cx = ny * tz - nz * ty
    cy = nz * tx - nx * tz
    cz = nx * ty - ny * tx
    return (-arm_i * cx + mx, -arm_i * cy + my, -arm_i * cz + mz,
            -arm_j * cx - mx, -arm_j * cy - my, -arm_j * cz - mz)


# A chunk: CHUNK contacts that the kernel gathers (the fields G_*), then common_law_chunk turns
# into the pair's outputs (O_*), in place. Field f of contact c sits at f * CHUNK + c of the
# thread's row, one array for inputs and outputs: LLVM then sees every access at a constant
# distance from another and vectorises the loop without run-time alias checks (with separate
# input and output arrays it needs too many and keeps the loop scalar). 64 contacts: the row
# (CHUNK_FIELDS = 42 fields, 21.5 kB) stays in the 32 kB level-1 cache.
CHUNK = 64
(G_DX, G_DY, G_DZ, G_D2, G_RI, G_RJ, G_VIX, G_VIY, G_VIZ, G_VJX, G_VJY, G_VJZ,
 G_WIX, G_WIY, G_WIZ, G_WJX, G_WJY, G_WJZ, G_R_EFF, G_M_EFF, G_INV_I_SUM, G_HX, G_HY, G_HZ,
 G_E_STAR, G_G_STAR, G_BETA, G_MU_S, G_MU_R) = range(29)
O_OUT = 29  # the pair's output row (kernels.PAIR_OUT_WIDTH = 10 fields)
O_H = 39  # the new tangential displacement (3 fields)
CHUNK_FIELDS = 42


@njit(cache=True, error_model="numpy")  # a division by zero in a case not selected must not raise
def common_law_chunk(chunk, part, n, dt, roll_a, clamp):
    """contact_force for the first n contacts gathered in row `part` of `chunk` (the fields
    G_*), with the sub-models declared `vectorised` (model.SUB_MODELS); writes each contact's output row (F on
    i, torque on i, torque on j, overlap / smaller radius) and new tangential displacement.

    The same sub-model functions in the same order as contact_force, without its branches on
    the model: the loop vectorises (4 contacts per instruction with AVX2) and gives the same
    bits (IEEE square roots and quotients are exact roundings, whatever the vector width).
    tests/test_contact.py holds it to contact_force, bit for bit."""
    for c in range(n):
        nx, ny, nz, delta, arm_i, arm_j, vx, vy, vz = pair_kinematics(
            chunk[part, G_DX * CHUNK + c], chunk[part, G_DY * CHUNK + c], chunk[part, G_DZ * CHUNK + c],
            chunk[part, G_D2 * CHUNK + c], chunk[part, G_RI * CHUNK + c], chunk[part, G_RJ * CHUNK + c],
            chunk[part, G_VIX * CHUNK + c], chunk[part, G_VIY * CHUNK + c], chunk[part, G_VIZ * CHUNK + c],
            chunk[part, G_VJX * CHUNK + c], chunk[part, G_VJY * CHUNK + c], chunk[part, G_VJZ * CHUNK + c],
            chunk[part, G_WIX * CHUNK + c], chunk[part, G_WIY * CHUNK + c], chunk[part, G_WIZ * CHUNK + c],
            chunk[part, G_WJX * CHUNK + c], chunk[part, G_WJY * CHUNK + c], chunk[part, G_WJZ * CHUNK + c])
        r_eff = chunk[part, G_R_EFF * CHUNK + c]
        m_eff = chunk[part, G_M_EFF * CHUNK + c]
        beta = chunk[part, G_BETA * CHUNK + c]
        f_el, s_n, a = hertz_normal(chunk[part, G_E_STAR * CHUNK + c], r_eff, delta)
        s_t = 8.0 * chunk[part, G_G_STAR * CHUNK + c] * a
        vn = vx * nx + vy * ny + vz * nz
        c_n = dashpot_coefficient(beta, s_n, m_eff)
        c_t = dashpot_coefficient(beta, s_t, m_eff)
        fn = f_el - c_n * vn
        fn = 0.0 if (clamp and fn < 0.0) else fn
        fn_abs = abs(fn)
        vtx = vx - vn * nx
        vty = vy - vn * ny
        vtz = vz - vn * nz
        ftx, fty, ftz, hx, hy, hz = mindlin_tangential(
            chunk[part, G_HX * CHUNK + c], chunk[part, G_HY * CHUNK + c], chunk[part, G_HZ * CHUNK + c],
            nx, ny, nz, vtx, vty, vtz, s_t, c_t, chunk[part, G_MU_S * CHUNK + c] * fn_abs, dt)
        wx = chunk[part, G_WIX * CHUNK + c] - chunk[part, G_WJX * CHUNK + c]
        wy = chunk[part, G_WIY * CHUNK + c] - chunk[part, G_WJY * CHUNK + c]
        wz = chunk[part, G_WIZ * CHUNK + c] - chunk[part, G_WJZ * CHUNK + c]
        mx, my, mz = rolling_type_a(wx, wy, wz, chunk[part, G_MU_R * CHUNK + c], fn_abs, arm_i,
                                    chunk[part, G_INV_I_SUM * CHUNK + c], dt)
        mx = mx if roll_a else 0.0
        my = my if roll_a else 0.0
        mz = mz if roll_a else 0.0
        tix, tiy, tiz, tjx, tjy, tjz = pair_torques(nx, ny, nz, ftx, fty, ftz, mx, my, mz, arm_i, arm_j)
        o = O_OUT * CHUNK + c
        chunk[part, o] = fn * nx + ftx
        chunk[part, o + CHUNK] = fn * ny + fty
        chunk[part, o + 2 * CHUNK] = fn * nz + ftz
        chunk[part, o + 3 * CHUNK] = tix
        chunk[part, o + 4 * CHUNK] = tiy
        chunk[part, o + 5 * CHUNK] = tiz
        chunk[part, o + 6 * CHUNK] = tjx
        chunk[part, o + 7 * CHUNK] = tjy
        chunk[part, o + 8 * CHUNK] = tjz
        ri = chunk[part, G_RI * CHUNK + c]
        rj = chunk[part, G_RJ * CHUNK + c]
        chunk[part, o + 9 * CHUNK] = delta / min(ri, rj)
        chunk[part, O_H * CHUNK + c] = hx
        chunk[part, (O_H + 1) * CHUNK + c] = hy
        chunk[part, (O_H + 2) * CHUNK + c] = hz


# -- the kernel's JKR functions, called from Python ----------------------------------------
def jkr_separation_overlap(work_of_adhesion: float, r_eff: float, e_star: float) -> float:
    """The (negative) overlap at which a JKR contact breaks under displacement control (m):
    the kernel's own function, called from Python."""
    return jkr_break_overlap.py_func(e_star, r_eff, work_of_adhesion)


def jkr_force_from_overlap(work_of_adhesion: float, r_eff: float, e_star: float, delta: float):
    """(contact radius a, elastic force F) on the stable JKR branch at overlap delta: the
    kernel's own solver, called from Python (the tests check it against the curve)."""
    f, _, a, _ = jkr_normal.py_func(e_star, r_eff, delta, work_of_adhesion)
    return a, f
