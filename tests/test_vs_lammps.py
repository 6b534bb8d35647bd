"""zbgym against LAMMPS (pair_style granular, the same Hertz-Mindlin law): an oblique
sphere-sphere impact and a small settled pile. Skipped, with the reason, without LAMMPS."""
import tempfile
from pathlib import Path

import numpy as np
import pytest

from zbgym.dem import EngineConfig, Interaction, Simulation, make_sphere
from zbgym.dem.materials import effective_shear_modulus, effective_youngs_modulus
from zbgym.dem.scenes import BED_DIAMETER, BED_MATERIAL, bed_simulation
from zbgym.verify import lammps as lmp

from .helpers import engine_config

pytestmark = [pytest.mark.lammps,
              pytest.mark.skipif(lmp.lmp_executable() is None,
                                 reason="LAMMPS is not installed (pip install 'lammps[mpi]')")]

M = BED_MATERIAL
XT = lmp.tangential_damping_ratio(effective_youngs_modulus(M, M), effective_shear_modulus(M, M))
R = BED_DIAMETER / 2


def run_lammps(pos, vel, lo, hi, law, dt, steps, extra=""):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp, "in.data")
        lmp.write_data(p, pos, vel, BED_DIAMETER, M.density, lo, hi)
        deck = lmp.granular_deck(law, dt, 0.3 * R, f"""{extra}
run {steps}
write_dump all custom final.txt id x y z vx vy vz omegax omegay omegaz""")
        _, files = lmp.run_deck(deck, {"in.data": p.read_text()})
    return lmp.read_dump(files["final.txt"])


def test_oblique_impact_matches_lammps():
    e, mu = 0.5, 0.3
    # Impact parameter half a diameter: normal and tangential parts of comparable size.
    pos = np.array([[-R * 1.01, -R / 2, 0.0], [R * 1.01, R / 2, 0.0]])
    vel = np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]])
    bodies = [make_sphere(p, R, 0, M.density, velocity=v) for p, v in zip(pos, vel)]
    sim = Simulation(bodies, [], [M], {(0, 0): Interaction(e, mu)}, ((-0.05,) * 3, (0.05,) * 3),
                     engine_config(gravity=(0, 0, 0), time_step_fraction=0.02, rolling_model="none"))
    steps = int(round(1.5e-3 / sim.dt))
    sim.run(steps)
    law = lmp.granular_law(M.youngs_modulus, e, M.poisson_ratio, XT, mu)
    ref = run_lammps(pos, vel, (-0.05,) * 3, (0.05,) * 3, law, sim.dt, steps)
    v_ref, w_ref = ref[:, 4:7], ref[:, 7:10]
    scale_v = np.abs(v_ref).max()
    scale_w = np.abs(w_ref).max()
    assert scale_w > 10  # the impact did spin the spheres
    np.testing.assert_allclose(sim.b_vel, v_ref, atol=5e-3 * scale_v)
    # Measured: velocities 0.24 %, spins 0.9 % of their peak apart.
    np.testing.assert_allclose(sim.b_omega, w_ref, atol=2e-2 * scale_w)
    np.testing.assert_allclose(sim.b_pos, ref[:, 1:4], atol=1e-3 * R)


def test_settled_pile_matches_lammps():
    # 504 granules poured as a 6 x 6 column into a 36 mm box and settled for 0.5 s; the
    # trajectories are chaotic, so the packing is compared: mean height and coordination.
    e, mu = 0.4, 0.6
    sim = bed_simulation(504, per_side=6, interaction=Interaction(e, mu),
                         config=engine_config(rolling_model="none"))
    pos0, vel0 = sim.b_pos.copy(), sim.b_vel.copy()
    steps = int(round(0.5 / sim.dt))
    sim.run(steps)
    side = float(sim.w_geom0[2, 0])
    law = lmp.granular_law(M.youngs_modulus, e, M.poisson_ratio, XT, mu)
    walls = "\n".join([f"fix wz all wall/gran granular {law} zplane 0.0 NULL",
                       f"fix wx all wall/gran granular {law} xplane 0.0 {side}",
                       f"fix wy all wall/gran granular {law} yplane 0.0 {side}",
                       "fix g all gravity 9.81 vector 0 0 -1"])
    ref = run_lammps(pos0, vel0, sim.lo, sim.hi, law, sim.dt, steps, walls)
    z_ours, z_ref = sim.b_pos[:, 2].mean(), ref[:, 3].mean()
    assert z_ours == pytest.approx(z_ref, rel=0.02)
    # Measured: mean height +1.1 %, 90th percentile +1.1 %, coordination -2 % against LAMMPS.
    assert np.percentile(sim.b_pos[:, 2], 90) == pytest.approx(np.percentile(ref[:, 3], 90), rel=0.025)
    d = np.linalg.norm(ref[:, None, 1:4] - ref[None, :, 1:4], axis=-1)
    coordination_ref = (np.count_nonzero(d < 2 * R) - len(ref)) / len(ref)
    assert sim.mean_contacts() == pytest.approx(coordination_ref, rel=0.1)
    assert sim.kinetic_energy() < 1e-6
