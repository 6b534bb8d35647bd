"""Figures of a calibration (PNG): a stage's response curve and convergence, the repose
solution set, the link between the two repose fidelities."""
from __future__ import annotations

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def stage_figure(history: list[dict], name: str, observable: str, target: float, target_se, recommended: float,
                 path) -> str:
    """Left: the evaluations on the response curve, the target (with its standard error) and
    the calibrated value. Right: |simulated - target| per evaluation and the best so far."""
    plt = _plt()
    ok = [h for h in history if h["status"] == "ok"]
    x = np.array([h["parameters"][name] for h in ok])
    y = np.array([h["value"] for h in ok])
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    order = np.argsort(x, kind="stable")
    a.plot(x[order], y[order], "-", color="0.7", lw=1)
    a.scatter(x, y, c=np.arange(len(x)), cmap="viridis", s=18, zorder=3, label="evaluations (colour: order)")
    a.axhline(target, color="k", lw=0.8, label="measured")
    if target_se:
        a.axhspan(target - target_se, target + target_se, color="k", alpha=0.1, label="+- its standard error")
    a.axvline(recommended, color="C3", lw=1, ls="--", label=f"calibrated {name} = {recommended:.4g}")
    a.set_xlabel(name)
    a.set_ylabel(observable)
    a.legend(fontsize=7)
    n = np.array([h["n"] for h in ok])
    err = np.abs(y - target)
    b.semilogy(n, np.maximum(err, 1e-12), "o", ms=4, label="|simulated - measured|")
    b.semilogy(n, np.maximum(np.minimum.accumulate(err), 1e-12), "-", label="best so far")
    b.set_xlabel("evaluation")
    b.set_ylabel(f"{observable} error")
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def solution_set_figure(surface, names: list[str], target: float, path, points=None, recommended=None,
                        title: str = "angle = target") -> dict:
    """Where a surface of the repose angle over (e_pp, mu_s_pp, mu_r_pp) meets the target:
    the contour angle = target in (mu_s_pp, mu_r_pp) at five values of e_pp (left), and the
    surface at the middle e_pp with the simulations on it (right). `surface` has bounds, X and
    predict(X) -> (mean, standard error)."""
    plt = _plt()
    g = 41
    axes_vals = [np.linspace(lo, hi, g) for lo, hi in surface.bounds]
    ie, i1, i2 = names.index("e_pp"), names.index("mu_s_pp"), names.index("mu_r_pp")
    grid = np.array(np.meshgrid(*axes_vals, indexing="ij")).reshape(len(names), -1).T
    mu, se = surface.predict(grid)
    inside = np.abs(mu - target) <= np.maximum(se, 1e-9)
    sol = grid[inside]
    span = {n: [float(sol[:, i].min()), float(sol[:, i].max())] if len(sol) else [None, None]
            for i, n in enumerate(names)}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    A, B = np.meshgrid(axes_vals[i1], axes_vals[i2], indexing="ij")
    cmap = plt.get_cmap("viridis")
    for j, e in enumerate(np.linspace(*surface.bounds[ie], 5)):
        pts = np.zeros((A.size, len(names)))
        pts[:, ie], pts[:, i1], pts[:, i2] = e, A.ravel(), B.ravel()
        m = surface.predict(pts)[0].reshape(A.shape)
        if m.min() <= target <= m.max():
            axes[0].contour(A, B, m, levels=[target], colors=[cmap(j / 4)])
        axes[0].plot([], [], color=cmap(j / 4), label=f"e_pp = {e:.2f}")  # legend entry
    if recommended is not None:
        axes[0].plot(recommended[i1], recommended[i2], "r*", ms=12, label="calibrated")
    axes[0].set_xlabel("mu_s_pp")
    axes[0].set_ylabel("mu_r_pp")
    axes[0].set_title(title)
    axes[0].legend(fontsize=7)
    pts = np.zeros((A.size, len(names)))
    pts[:, ie], pts[:, i1], pts[:, i2] = surface.bounds[ie].mean(), A.ravel(), B.ravel()
    m = surface.predict(pts)[0].reshape(A.shape)
    im = axes[1].contourf(A, B, m, levels=15, cmap="magma")
    if m.min() <= target <= m.max():
        axes[1].contour(A, B, m, levels=[target], colors="w")
    axes[1].scatter(surface.X[:, i1], surface.X[:, i2], c="c", s=6, label="low-fidelity runs (all e_pp)")
    if points is not None and len(points):
        P = np.asarray(points)
        axes[1].scatter(P[:, i1], P[:, i2], c="lime", marker="s", s=18, label="paper runs")
    fig.colorbar(im, ax=axes[1], label="angle of repose (deg)")
    axes[1].set_xlabel("mu_s_pp")
    axes[1].set_ylabel("mu_r_pp")
    axes[1].set_title(f"angle at e_pp = {surface.bounds[ie].mean():.2f}")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"target": float(target), "fraction_of_box": float(inside.mean()), "span": span, "figure": str(path)}


def link_figure(high_runs: list[dict], link: dict | None, target: float, t_low: float, path) -> str:
    """The paper runs against the low-fidelity surface's prediction at their points, with the
    fitted link paper = a + b f and the target mapped through it."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 4))
    f = np.array([h["surrogate"] for h in high_runs])
    y = np.array([h["angle"] for h in high_runs])
    phases = np.array([h["phase"] for h in high_runs])
    for ph, mk in (("spread", "o"), ("set", "s")):
        sel = phases == ph
        if sel.any():
            ax.scatter(f[sel], y[sel], marker=mk, label=f"paper runs ({'spread over the range' if ph == 'spread' else 'on the solution set'})")
    if link is not None and len(f):
        xs = np.linspace(min(f.min(), t_low) - 1, max(f.max(), t_low) + 1, 50)
        ax.plot(xs, link["a"] + link["b"] * xs, "k-", lw=1,
                label=f"link: paper = {link['a']:.2f} + {link['b']:.2f} f")
    ax.axhline(target, color="C3", lw=0.8, ls="--", label=f"measured {target:.2f} deg")
    ax.axvline(t_low, color="C3", lw=0.8, ls=":", label=f"mapped target f = {t_low:.2f} deg")
    ax.set_xlabel("low-fidelity (fast) surface at the run's point (deg)")
    ax.set_ylabel("paper angle (deg)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def repose_convergence_figure(low: dict, high_runs: list[dict], target: float, t_low: float, path) -> str:
    """Left: each fast run's angle in order (the Sobol design, then the calibrator's points)
    and the target mapped to the fast scale. Right: each paper run's angle in order and the
    measured target."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    y = np.array(low["angles"])
    n = np.arange(1, len(y) + 1)
    d = low["design"]
    a.plot(n[:d], y[:d], "o", color="0.6", ms=4, label="Sobol design")
    a.plot(n[d:], y[d:], "o", color="C0", ms=4, label="calibrator's points")
    a.axhline(t_low, color="C3", ls=":", label=f"target on the fast scale ({t_low:.2f} deg)")
    a.set_xlabel("fast run")
    a.set_ylabel("fast angle (deg)")
    a.legend(fontsize=7)
    if high_runs:
        v = np.array([h["angle"] for h in high_runs])
        m = np.arange(1, len(v) + 1)
        spread = np.array([h["phase"] == "spread" for h in high_runs])
        b.plot(m[spread], v[spread], "o", color="0.6", label="spread over the range")
        b.plot(m[~spread], v[~spread], "s", color="C1", label="on the predicted solution set")
    b.axhline(target, color="C3", ls="--", label=f"measured {target:.2f} deg")
    b.set_xlabel("paper run")
    b.set_ylabel("paper angle (deg)")
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)
