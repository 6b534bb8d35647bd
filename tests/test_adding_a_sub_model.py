"""A new sub-model touches two files (docs/effects.md, "Adding a sub-model"): the worked
example, moisture-dependent friction as a tangential sub-model, applied to a copy of the
package in exactly `zbgym/dem/model.py` and `zbgym/dem/contact.py`, then run. The kernel is
compiled from those sources (numba cannot add a branch to a compiled kernel from a test
module), so the copy compiles afresh: behind the slow marker."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

MODEL_EDITS = [
    ("TANGENTIAL_MINDLIN = 0\n", "TANGENTIAL_MINDLIN, TANGENTIAL_WET = 0, 1\n"),
    ('"damping_exponent", "damping_d_ref", "reference_speed", "overlap_share")\n',
     '"damping_exponent", "damping_d_ref", "reference_speed", "overlap_share", "wet_friction_ratio")\n'),
    (" C_DAMP_EXP, C_DAMP_D_REF, C_V_REF, C_OVERLAP_SHARE) = range(len(COLUMNS))\n",
     " C_DAMP_EXP, C_DAMP_D_REF, C_V_REF, C_OVERLAP_SHARE, C_WET) = range(len(COLUMNS))\n"),
    ("SUB_MODELS = {\n", "def _fill_wet(coef, law, table):\n"
                         "    coef[:, :, C_WET] = law.coefficient(\"wet_friction_ratio\")\n\n\nSUB_MODELS = {\n"),
    ('                            doc="Mindlin no-slip with Coulomb cap"),\n',
     '                            doc="Mindlin no-slip with Coulomb cap"),\n'
     '        "wet": SubModel(TANGENTIAL_WET, 3, {"wet_friction_ratio": (0.7, 0.1, 1.0)},\n'
     '                        columns=("wet_friction_ratio",), fill=_fill_wet, lammps_note="no LAMMPS counterpart",\n'
     '                        doc="Mindlin with a wetted Coulomb cap"),\n'),
]
CONTACT_EDITS = [
    # the coefficient row travels as a tuple of len(COLUMNS), passed by value (numba's tuples
    # have a length fixed at compile time)
    ("assert len(COLUMNS) == 11,", "assert len(COLUMNS) == 12,"),
    ("            coef[ma, mb, 10])", "            coef[ma, mb, 10], coef[ma, mb, 11])"),
    ("ROLLING_A, ROLLING_C, ROLLING_NONE, TANGENTIAL_MINDLIN)",
     "ROLLING_A, ROLLING_C, ROLLING_NONE, TANGENTIAL_MINDLIN, TANGENTIAL_WET, C_WET, M_TANGENTIAL)"),
    ('"tangential": (TANGENTIAL_MINDLIN,)', '"tangential": (TANGENTIAL_MINDLIN, TANGENTIAL_WET)'),
    ("    ftx, fty, ftz, hx, hy, hz = mindlin_tangential(h[0], h[1], h[2], nx, ny, nz, vtx, vty, vtz,\n"
     "                                                   s_t, c_t, cf[C_MU_S] * fn_abs, dt)\n",
     "    cap = cf[C_MU_S] * fn_abs\n"
     "    if model[M_TANGENTIAL] == TANGENTIAL_WET:\n"
     "        cap = cf[C_WET] * cf[C_MU_S] * fn_abs\n"
     "    ftx, fty, ftz, hx, hy, hz = mindlin_tangential(h[0], h[1], h[2], nx, ny, nz, vtx, vty, vtz,\n"
     "                                                   s_t, c_t, cap, dt)\n"),
]

PROBE = r"""
import json
from zbgym.benches import slip
from zbgym.dem import ContactLaw, EngineConfig
from zbgym.dem.model import lammps_counterparts
wet = ContactLaw(tangential="wet", coefficients={"wet_friction_ratio": 0.5})
dry = slip.run({"mu_s_pw": 0.4}).value
wetted = slip.run({"mu_s_pw": 0.8}, config=EngineConfig(law=wet)).value
try:
    ContactLaw(tangential="wet", coefficients={"wet_friction_ratio": 1.5})
    refused = ""
except ValueError as err:
    refused = str(err)
print(json.dumps({"dry": dry, "wet": wetted, "vectorised": wet.vectorised, "history": wet.history_width,
                  "lammps_missing": lammps_counterparts(wet)[0], "refused": refused}))
"""


def _patch(path: Path, edits):
    text = path.read_text()
    for old, new in edits:
        assert text.count(old) == 1, f"{path.name}: the worked example's anchor moved: {old[:60]!r}"
        text = text.replace(old, new)
    path.write_text(text)


@pytest.mark.slow  # the copy's kernel compiles from nothing: 1-3 minutes
def test_the_worked_sub_model_needs_two_files_and_runs(tmp_path):
    for name in ("zbgym", "calibrators"):
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    before = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*.py")}
    _patch(tmp_path / "zbgym/dem/model.py", MODEL_EDITS)
    _patch(tmp_path / "zbgym/dem/contact.py", CONTACT_EDITS)
    changed = sorted(str(p) for p, b in before.items() if (tmp_path / p).read_bytes() != b)
    assert changed == ["zbgym/dem/contact.py", "zbgym/dem/model.py"]
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "XDG_CACHE_HOME": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, cwd=tmp_path,
                         timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    # a Coulomb cap of 0.5 x 0.8 is the dry cap of 0.4: the board slips at the same angle
    # (atan 0.4 = 21.8 deg plus the criterion's lag), through the contact-by-contact law
    assert r["wet"] == pytest.approx(r["dry"], abs=1e-6) and 21.8 < r["dry"] < 22.5
    assert r["vectorised"] is False and r["history"] == 3
    assert any("tangential wet" in m for m in r["lammps_missing"])
    assert "wet_friction_ratio" in r["refused"] and "[0.1, 1]" in r["refused"]
