"""Scenes: STL files in, scene files with one-line refusals, the shipped examples, a discharge
whose mass balances, and `zbgym run`."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from zbgym.cli import main
from zbgym.dem.meshes import Mesh
from zbgym.scene import GeometryError, load_mesh, load_scene, read_stl, steady_rate, write_stl
from zbgym.scene.examples import EXAMPLES, hopper_scene
from zbgym.scene.geometry import drum_facets, hopper_facets

CUBE = np.array([[[0, 0, 0], [1, 1, 0], [1, 0, 0]], [[0, 0, 0], [0, 1, 0], [1, 1, 0]],
                 [[0, 0, 1], [1, 0, 1], [1, 1, 1]], [[0, 0, 1], [1, 1, 1], [0, 1, 1]],
                 [[0, 0, 0], [1, 0, 0], [1, 0, 1]], [[0, 0, 0], [1, 0, 1], [0, 0, 1]],
                 [[0, 1, 0], [1, 1, 1], [1, 1, 0]], [[0, 1, 0], [0, 1, 1], [1, 1, 1]],
                 [[0, 0, 0], [0, 0, 1], [0, 1, 1]], [[0, 0, 0], [0, 1, 1], [0, 1, 0]],
                 [[1, 0, 0], [1, 1, 0], [1, 1, 1]], [[1, 0, 0], [1, 1, 1], [1, 0, 1]]], float)


def ascii_stl(path: Path, facets):
    lines = ["solid cube"]
    for f in facets:
        lines += ["  facet normal 0 0 0", "    outer loop"] + [f"      vertex {x} {y} {z}" for x, y, z in f] + \
                 ["    endloop", "  endfacet"]
    path.write_text("\n".join(lines + ["endsolid cube"]) + "\n")


def test_binary_and_ascii_stl_read_alike_and_weld_to_a_closed_cube(tmp_path):
    write_stl(tmp_path / "b.stl", CUBE)
    ascii_stl(tmp_path / "a.stl", CUBE)
    np.testing.assert_allclose(read_stl(tmp_path / "b.stl"), read_stl(tmp_path / "a.stl"), rtol=1e-6)
    cube = load_mesh(tmp_path / "a.stl", 1, scale=0.01, closed=True)
    assert len(cube.vertices) == 8 and len(cube.edges) == 18 and cube.closed
    assert cube.area() == pytest.approx(6e-4)


def test_bad_mesh_files_are_one_line_errors_naming_the_file(tmp_path):
    with pytest.raises(GeometryError, match="nothere.stl: no such file"):
        load_mesh(tmp_path / "nothere.stl", 1)
    (tmp_path / "junk.stl").write_bytes(b"\x00\x01garbage")
    with pytest.raises(GeometryError, match="junk.stl: (not a readable STL file|the file holds no triangles)"):
        load_mesh(tmp_path / "junk.stl", 1)
    ascii_stl(tmp_path / "open.stl", CUBE[:-1])
    with pytest.raises(GeometryError, match="open.stl: the surface must be closed, but 3 of its 18 edges"):
        load_mesh(tmp_path / "open.stl", 1, closed=True)
    flat = CUBE.copy()
    flat[0] = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
    ascii_stl(tmp_path / "sliver.stl", flat)
    with pytest.raises(GeometryError, match="sliver.stl: mesh 'sliver': triangle 0 has zero area"):
        load_mesh(tmp_path / "sliver.stl", 1)


def test_the_shipped_parts_are_what_their_files_say():
    hopper = load_mesh(EXAMPLES / "hopper.stl", 0, scale=1e-3)
    assert len(hopper.triangles) >= 5000  # the speed figure's mesh
    np.testing.assert_allclose(hopper.facets(), hopper_facets(0.03), atol=1e-7)  # float32 in the file
    drum = load_mesh(EXAMPLES / "drum.stl", 0, scale=1e-3, closed=True)
    np.testing.assert_allclose(drum.facets(), drum_facets(), atol=1e-7)
    for name in ("hopper.toml", "drum.toml"):
        scene = load_scene(EXAMPLES / name)
        assert scene.fills and scene.meshes


def copy_example(tmp_path, name="hopper.toml", replace=None):
    for f in EXAMPLES.iterdir():
        if f.is_file():  # a run of the shipped file leaves its output folder beside it
            shutil.copy(f, tmp_path / f.name)
    path = tmp_path / name
    if replace:
        text = path.read_text()
        for old, new in replace.items():
            assert old in text, old
            text = text.replace(old, new)
        path.write_text(text)
    return path


@pytest.mark.parametrize("replace,message", [
    ({"sample_every_s = 0.01": "sample_every_s = 0.01\nspeed = 3"}, "unknown key 'speed'"),
    ({'file = "hopper.stl"': 'file = "missing.stl"'}, r"\[\[mesh\]\] 1: .*missing.stl: no such file"),
    ({'material = "steel"\n\n[[mesh]]': 'material = "brass"\n\n[[mesh]]'}, "unknown material 'brass'"),
    ({"count = 3000": "count = 300000"}, r"a fill of 300000 granules: its region holds \d+ at most"),
    ({"count = 3000": "count = -3"}, "count must be a whole number >= 1"),
    ({'kind = "translation"': 'kind = "wobble"'}, "motion kind must be translation, rotation or vibration"),
    ({"restitution = 0.5": "restitution = 1.5"}, r"restitution must be a number in \(0, 1\]"),
    ({'format = "zbgym-scene/1"': 'format = "other"'}, "format must be 'zbgym-scene/1'"),
])
def test_bad_scene_files_are_refused_in_one_line_before_any_run(tmp_path, capsys, replace, message):
    path = copy_example(tmp_path, replace=replace)
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err
    assert err.startswith("zbgym: error: ") and str(path) in err
    import re

    assert re.search(message, err), err


def test_a_mesh_outside_the_domain_is_refused(tmp_path, capsys):
    path = copy_example(tmp_path, replace={"stiffness_scale = 0.1": "stiffness_scale = 0.1\n"
                                           "domain_m = [[-0.1, -0.1, -0.2], [0.1, 0.1, 0.3]]"})
    write_stl(tmp_path / "gate.stl", hopper_facets(0.03)[:4] * 1e3 + 5e3)
    assert main(["run", str(path)]) == 2
    assert "'gate' lies outside the domain" in capsys.readouterr().err


def test_a_small_discharge_balances_its_mass_and_fits_a_steady_rate():
    scene = hopper_scene(orifice_diameter=0.03, count=400, duration=0.25, settle=0.12, diameter=0.06, height=0.08)
    result = scene.run()
    s, df = result.summary, result.samples
    assert s["removed_granules"] > 50
    # What left through the outlet passed the orifice first; granules are neither made nor lost.
    assert s["orifice"]["passed_kg"] >= s["removed_kg"] > 0
    assert s["granules_left"] + s["removed_granules"] == 400
    assert np.all(np.diff(df["orifice_kg"]) >= 0) and np.all(np.diff(df["removed_kg"]) >= 0)
    assert df["orifice_kg"].iloc[0] == 0.0  # nothing passes the closed gate while settling
    rate, sd = s["orifice"]["steady_rate_kg_s"], s["orifice"]["steady_rate_sd_kg_s"]
    assert rate > 0 and 0 < sd < 0.2 * rate


def test_steady_rate_recovers_a_known_rate():
    t = np.linspace(0, 1, 101)
    m = 0.3 * np.clip(t - 0.2, 0, None)
    rate, sd = steady_rate(t, m)
    assert rate == pytest.approx(0.3, rel=1e-9) and sd < 1e-9


def test_zbgym_run_writes_samples_summary_and_a_figure(tmp_path, capsys):
    path = copy_example(tmp_path, replace={"count = 3000": "count = 200", "duration_s = 0.5": "duration_s = 0.05",
                                           "settle_s = 0.25": "settle_s = 0.05"})
    import xml.etree.ElementTree as ET

    import meshio

    vtk = tmp_path / "vtk"
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--json", "--vtk", str(vtk), "--vtk-every",
                 "0.02"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["granules_at_start"] == 200 and "orifice" in summary
    for f in ("out/samples.csv", "out/summary.json", "out/samples.png", "vtk/scene.pvd", "vtk/scene_walls.pvd"):
        assert (tmp_path / f).exists(), f
    # The granules' first frame holds every granule; the gate moves, so every frame has its walls.
    assert len(meshio.read(vtk / "scene_00000.vtu").points) == 200
    frames = [d.get("file") for d in ET.parse(vtk / "scene.pvd").getroot().iter("DataSet")]
    walls = [d.get("file") for d in ET.parse(vtk / "scene_walls.pvd").getroot().iter("DataSet")]
    assert len(frames) == len(walls) >= 4  # 0.1 s at a frame every 0.02 s


def test_a_mesh_of_named_material_takes_its_declared_contact():
    scene = hopper_scene(count=10, duration=0.01, settle=0.0, diameter=0.06, height=0.08)
    sim = scene.build()
    steel = sim.materials.index(next(m for m in sim.materials if m.name == "steel"))
    assert sim.meshes[0].material == steel
    assert sim.table.defined[0, steel]
    assert isinstance(sim.meshes[0], Mesh)


def test_beverloo_fit_recovers_its_correlation_and_tells_a_wrong_exponent():
    from zbgym.verify.beverloo import G, fit

    d, rho = 5e-3, 600.0
    D = np.array([5, 6.5, 8, 10, 12]) * d

    def runs(n):
        w = 0.58 * rho * np.sqrt(G) * (D - 1.6 * d) ** n
        return [{"orifice_m": x, "rate_kg_s": y, "rate_sd_kg_s": 0.002 * y, "bulk_density_kg_m3": rho}
                for x, y in zip(D, w * (1 + 0.002 * np.array([1, -1, 1, -1, 1])))]

    good = fit(runs(2.5), d)
    assert abs(good["exponent"] - 2.5) < 2 * good["exponent_sd"] + 0.02 and abs(good["exponent"] - 2.5) < 0.3
    assert good["C_at_5_2"] == pytest.approx(0.58, rel=0.02) and good["k_at_5_2"] == pytest.approx(1.6, abs=0.1)
    wrong = fit(runs(3.0), d)
    assert abs(wrong["exponent"] - 2.5) > 0.3  # a discharge that scaled as D^3 would fail the check


def test_an_inlet_makes_its_mass_flow_and_an_outlet_times_residence():
    from zbgym.dem.meshes import plane_mesh
    from zbgym.scene import BoxRegion, Probe, Scene

    scene = Scene(duration=0.3, sample_every=0.01, stiffness_scale=0.1, domain=((-0.3, -0.1, -0.1), (0.1, 0.1, 0.08)))
    chute = plane_mesh((0, 0, 0), (1, 0, 0.3), (0, 1, 0), 0.05, 0.02, 0, n_triangles=20, name="chute")
    scene.add_mesh(chute)
    scene.inlet(BoxRegion((-0.04, -0.015, 0.03), (-0.02, 0.015, 0.05)), rate=0.02, stop=0.2)
    scene.outlet_below(-0.03)
    scene.probe(Probe("line", "flow", (0.0, 0.0, 0.015), (0.0, 0.0, -1.0)))
    result = scene.run()
    s, df = result.summary, result.samples
    m = scene.granule.material.density * scene.granule.mean_volume()
    made_kg = s["granules_made"] * m
    assert made_kg == pytest.approx(0.02 * 0.2, abs=1.01 * m)  # all that was due, to one granule
    assert df["made"].is_monotonic_increasing and df["made"].iloc[-1] == s["granules_made"]
    assert s["granules_at_start"] == 0
    assert s["granules_left"] + s["removed_granules"] == s["granules_made"]
    assert s["removed_granules"] > 0 and 0 < s["residence_median_s"] < 0.3


def test_beverloo_errors_take_the_fill_to_fill_scatter_when_fills_repeat():
    # Two fills whose rates differ by 4 % while each rate's own error says 0.2 %: the fit's
    # errors must grow to the fills' scatter, not shrink to the runs' own errors.
    from zbgym.verify.beverloo import G, fit, replicate_scatter

    d, rho = 5e-3, 600.0
    D = np.array([5, 6.5, 8, 10, 12]) * d
    w = 0.58 * rho * np.sqrt(G) * (D - 1.6 * d) ** 2.5
    one = [{"orifice_m": x, "rate_kg_s": y, "rate_sd_kg_s": 0.002 * y, "bulk_density_kg_m3": rho} for x, y in zip(D, w)]
    two = [dict(r, rate_kg_s=r["rate_kg_s"] * (1.02 if k % 2 else 0.98)) for r in one for k in range(2)]
    rel, dof = replicate_scatter(two)
    assert dof == 5 and rel == pytest.approx(0.02 * np.sqrt(2), rel=1e-6)
    assert replicate_scatter(one) == (0.0, 0)
    f = fit(two, d)
    assert f["C_at_5_2"] == pytest.approx(0.58, rel=0.02) and f["C_at_5_2_sd"] > 0.005
