"""What a scene measures: the granules its outlets take (count, mass, residence time), the mass
through a plane, the mass in a region and the load on a mesh, sampled after each compiled call.

A granule is followed by its body id (Simulation.body_id), so removals and re-ordering do not
confuse one granule with another. A plane counts a granule's centre crossing it along the
probe's normal (back and forth cancels); a granule an outlet takes while still on the plane's
near side counts as having crossed it (it cannot reach the outlet otherwise).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

# A steady discharge rate is fitted to the cumulative mass between these fractions of what passed.
STEADY_WINDOW = (0.2, 0.8)


def steady_rate(times: np.ndarray, mass: np.ndarray, window=STEADY_WINDOW) -> tuple[float, float]:
    """The mass flow rate (kg/s) fitted by least squares to the cumulative mass through a plane
    while it rose from window[0] to window[1] of its final value, and its standard error; nan
    when fewer than 4 samples fall in the window."""
    total = mass[-1] if len(mass) else 0.0
    if total <= 0:
        return float("nan"), float("nan")
    keep = (mass >= window[0] * total) & (mass <= window[1] * total)
    if keep.sum() < 4:
        return float("nan"), float("nan")
    t, m = times[keep], mass[keep]
    A = np.column_stack([t, np.ones_like(t)])
    coef, res, *_ = np.linalg.lstsq(A, m, rcond=None)
    resid = m - A @ coef
    s2 = float(resid @ resid) / max(1, len(t) - 2)
    cov = s2 * np.linalg.inv(A.T @ A)
    return float(coef[0]), float(np.sqrt(cov[0, 0]))


class Sampler:
    def __init__(self, scene, sim):
        self.scene = scene
        # An inlet-only scene opens with its inlet's first granule: the inlet's, not the fill's.
        self.made = sum(inlet.made for inlet in scene.inlets)
        self.n0 = sim.n_bodies - self.made
        self.mass0 = float(sim.b_mass.sum()) if self.n0 else 0.0
        self.removed_mass = 0.0
        self.removed_count = 0
        self.residence: list[float] = []
        self.t_open = 0.0
        n_all = int(sim.body_id.max()) + 1
        self.body_mass = np.zeros(n_all)
        self.body_mass[sim.body_id] = sim.b_mass
        self.entry = np.zeros(n_all)  # when each granule came in (its fill: 0; an inlet's: then)
        self.flows = [p for p in scene.probes if p.kind == "flow"]
        self.side = {p.name: self._side(p, sim) for p in self.flows}
        self.passed = {p.name: 0.0 for p in self.flows}
        self.last = {p.name: (0.0, np.zeros(6), 0.0) for p in scene.probes if p.kind == "mesh"}
        self.rows: list[dict] = []
        self._builds_seen = -1  # the engine's list builds at the last look at the outlets

    @staticmethod
    def _side(probe, sim) -> np.ndarray:
        """+1 / -1 per body id: its centre before / past the plane along the normal."""
        n = np.asarray(probe.normal, float)
        n = n / np.linalg.norm(n)
        side = np.zeros(int(sim.body_id.max()) + 1)
        side[sim.body_id] = np.where((sim.b_pos - np.asarray(probe.point, float)) @ n > 0, -1.0, 1.0)
        return side

    def opened(self, sim):
        self.t_open = sim.time
        self.entry[:] = np.maximum(self.entry, sim.time)  # the fill's residence counts from the opening
        self._open_outlets(sim)

    def _open_outlets(self, sim):
        if not sim.sinks:
            for point, normal in self.scene.outlets:
                sim.add_sink(point, normal)

    def added(self, sim, indices):
        """Granules an inlet just made (their indices in sim): followed from now on."""
        ids = sim.body_id[indices]
        n_all = int(ids.max()) + 1
        if n_all > len(self.body_mass):
            grow = n_all - len(self.body_mass)
            self.body_mass = np.concatenate([self.body_mass, np.zeros(grow)])
            self.entry = np.concatenate([self.entry, np.zeros(grow)])
            for p in self.flows:
                self.side[p.name] = np.concatenate([self.side[p.name], np.zeros(grow)])
        self.body_mass[ids] = sim.b_mass[indices]
        self.entry[ids] = sim.time
        self.made += len(ids)
        for p in self.flows:
            self.side[p.name][ids] = self._side(p, sim)[ids]

    def outlets(self, sim):
        """Account for the granules the outlets took since the last look. The outlets are the
        engine's sinks (Simulation.add_sink, from the opening on): a granule leaves at the
        engine's next list build after it crosses, which its own fall brings within a few steps,
        and costs no list build of its own. Where the engine built no list since the last look
        (a quiet scene), what lies past an outlet is taken now."""
        if not self.scene.outlets or sim.n_bodies == 0:
            return
        self._open_outlets(sim)
        if sim.n_rebuilds == self._builds_seen:
            sim.sink_now()
        self._builds_seen = sim.n_rebuilds
        ids, mass, when = sim.take_sunk()
        if not len(ids):
            return
        for p in self.flows:  # taken before the plane saw them cross: they crossed
            before = self.side[p.name][ids] > 0
            self.passed[p.name] += float(self.body_mass[ids[before]].sum())
            self.side[p.name][ids[before]] = -1.0
        self.removed_mass += float(mass.sum())
        self.removed_count += len(ids)
        self.residence += list(when - self.entry[ids])

    def sample(self, sim):
        row = {"time_s": sim.time, "granules": sim.n_bodies, "removed_kg": self.removed_mass}
        if self.scene.inlets:
            row["made"] = self.made
        for p in self.scene.probes:
            if p.kind == "flow":
                side = self._side(p, sim)
                ids = sim.body_id
                crossed = side[ids] - self.side[p.name][ids]  # -2: crossed along the normal
                self.passed[p.name] += float(-0.5 * (crossed * self.body_mass[ids]).sum())
                self.side[p.name][ids] = side[ids]
                row[f"{p.name}_kg"] = self.passed[p.name]
            elif p.kind == "mass":
                row[f"{p.name}_kg"] = float(sim.b_mass[p.region.contains(sim.b_pos)].sum())
            else:
                k = self.scene._mesh_index[p.mesh]
                load = sim.mesh_load(k)
                t0, imp0, work0 = self.last[p.name]
                imp = np.concatenate([load["impulse"], load["angular_impulse"]])
                dt = sim.time - t0
                avg = (imp - imp0) / dt if dt > 0 else np.zeros(6)
                for a, axis in enumerate("xyz"):
                    row[f"{p.name}_force_{axis}_n"] = avg[a]
                    row[f"{p.name}_torque_{axis}_nm"] = avg[3 + a]
                row[f"{p.name}_power_w"] = (load["work"] - work0) / dt if dt > 0 else 0.0
                self.last[p.name] = (sim.time, imp, load["work"])
        self.rows.append(row)

    def table(self) -> pd.DataFrame:
        return pd.DataFrame(self.rows)

    def summary(self, sim) -> dict:
        df = self.table()
        out = {"granules_at_start": self.n0, "mass_at_start_kg": self.mass0, "granules_made": self.made,
               "granules_left": sim.n_bodies,
               "removed_granules": self.removed_count, "removed_kg": self.removed_mass,
               "simulated_s": sim.time, "time_step_s": sim.dt}
        if self.residence:
            r = np.asarray(self.residence)
            out.update(residence_mean_s=float(r.mean()), residence_median_s=float(np.median(r)))
        for p in self.flows:
            if len(df) == 0:
                continue
            after = df["time_s"].to_numpy() >= self.t_open
            rate, sd = steady_rate(df["time_s"].to_numpy()[after], df[f"{p.name}_kg"].to_numpy()[after])
            out[p.name] = {"passed_kg": self.passed[p.name], "steady_rate_kg_s": rate, "steady_rate_sd_kg_s": sd}
        for p in self.scene.probes:
            if p.kind == "mesh" and len(df):
                keep = df["time_s"].to_numpy() > self.t_open
                out[p.name] = {"mean_power_w": float(df.loc[keep, f"{p.name}_power_w"].mean()),
                               "mean_torque_nm": [float(df.loc[keep, f"{p.name}_torque_{a}_nm"].mean()) for a in "xyz"]}
        return out
