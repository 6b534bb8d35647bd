"""`zbgym calibrate`: stages, store, resume after kill -9, Dask, the multi-fidelity repose
stage, bad input, the report and the material card."""
from __future__ import annotations

import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests import surrogate_env
from zbgym.campaign import CampaignStore, calibrate
from zbgym.campaign.evaluate import Evaluator, make_task
from zbgym.campaign.multifidelity import fit_link, run_repose_stage
from zbgym.campaign.stages import DEFAULT_RANGES, Stage, stages_from
from zbgym.cli import main
from zbgym.measurements import read_measurements, study_measurements
from zbgym.pool import WorkerLost, WorkerPool

QUICK = ["--quick", "--workers", "1"]


def _cli(args, capsys):
    rc = main(args)
    out, err = capsys.readouterr()
    return rc, out, err


# -- the stages and their targets -------------------------------------------------------------
def test_stages_follow_the_study_order_with_pooled_targets():
    stages = stages_from(study_measurements(), DEFAULT_RANGES)
    assert [s.test for s in stages] == ["drop", "slip", "roll", "repose"]
    drop = stages[0]
    assert drop.varied == ("e_pw",) and drop.target == 4.69
    assert drop.target_se == pytest.approx(0.862 / np.sqrt(5))
    assert stages[1].target_se is None  # the file gives no spread for the slip
    # repose: the file's geometry; the lift is the converged paper bench's, not the experiment's
    # (and a cylinder tall enough for a loose fill: its height is a numerical setting)
    assert stages[3].conditions == {"cylinder_diameter_mm": 60.0, "fill_height_mm": 100.0, "sheet_side_mm": 180.0,
                                    "cylinder_height_mm": 150.0}


def test_a_repose_with_several_condition_sets_is_refused():
    text = ("test,cylinder_diameter_mm,observable,value\nrepose,40,angle_of_repose_deg,17\n"
            "repose,50,angle_of_repose_deg,18\n")
    table = read_measurements(text.splitlines(), "two.csv")
    with pytest.raises(ValueError, match="repose rows hold 2 condition sets"):
        stages_from(table, DEFAULT_RANGES)


# -- the store --------------------------------------------------------------------------------
def test_store_keeps_exact_floats_and_refuses_another_campaign(tmp_path):
    s = CampaignStore(tmp_path / "c.sqlite")
    assert s.claim({"a": 1}, resume=False) is False
    v = 0.1 + 0.2
    s.put({"key": "k", "stage": "drop", "env": "e", "fidelity": None, "seed": 3, "parameters": {"e_pw": 1 / 3},
           "value": v, "status": "ok", "error": "", "attempt": 0, "info": {"x": np.float64(2.5)}, "seconds": 0.1,
           "version": "0"})
    s.close()
    s = CampaignStore(tmp_path / "c.sqlite")
    row = s.get("k")
    assert row["value"] == v and row["parameters"]["e_pw"] == 1 / 3 and row["info"] == {"x": 2.5}
    assert s.db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    with pytest.raises(ValueError, match="different campaign.*a"):
        s.claim({"a": 2}, resume=True)
    with pytest.raises(ValueError, match="--resume"):
        s.claim({"a": 1}, resume=False)
    assert s.claim({"a": 1}, resume=True) is True


# -- the whole command ------------------------------------------------------------------------
def test_quick_calibration_writes_report_results_and_a_loadable_card(tmp_path, capsys):
    out = tmp_path / "c"
    rc, stdout, err = _cli(["calibrate", *QUICK, "--tests", "drop,slip", "--out", str(out), "--json"], capsys)
    assert rc == 0, err
    res = json.loads(stdout)
    tests = {t["test"]: t for t in res["tests"]}
    # deterministic benches: the calibrated values reproduce the measurements closely
    assert tests["drop"]["simulated"] == pytest.approx(4.69, rel=0.01)
    assert tests["slip"]["simulated"] == pytest.approx(37.04, rel=0.01)
    # 8 per stage, a check run each, and one run of each test at the card's values (the fit)
    assert res["evaluations"]["run"] == 2 * 8 + 2 + 2 and res["evaluations"]["failed"] == 0
    for f in ("report.md", "results.json", "material.json", "figures/drop.png", "figures/slip.png"):
        assert (out / f).stat().st_size > 0, f
    report = (out / "report.md").read_text()
    assert "| e_pw |" in report and "figures/drop.png" in report
    # the card drives the benches with one argument, and gives the check run's number
    from zbgym.benches import drop

    card = out / "material.json"
    with_card = drop.run(material=card).value
    # the card's six parameters, exactly, with the impact at the converged step as its fit ran it
    assert with_card == drop.run(res["parameters"], config=drop.CONVERGED).value
    # the stage ran the study's drop procedure (no friction): the friction the card adds
    # changes a vertical drop only in the last digits
    assert with_card == pytest.approx(tests["drop"]["simulated"], rel=1e-6)
    import gymnasium as gym

    env = gym.make("zbgym/Slip-v0", material=card)
    env.reset(seed=0)
    info = env.step(env.unwrapped.to_action({"mu_s_pw": res["parameters"]["mu_s_pw"]}))[4]
    assert info["parameters"]["e_pw"] == res["parameters"]["e_pw"]  # the card's e_pw under the varied one
    from zbgym.benches import slip

    # (the action's round trip moves mu_s_pw in its last digits)
    assert info["slip_angle_deg"] == pytest.approx(
        slip.run({"mu_s_pw": res["parameters"]["mu_s_pw"]}, material=card).value, rel=1e-7)
    # the stage ran the study's slip procedure (no rolling friction); the card's mu_r_pw
    # resists the board's rocking on the plate, which moves the onset by thousandths of a degree
    assert info["slip_angle_deg"] == pytest.approx(tests["slip"]["simulated"], abs=0.01)


def _count(db: Path) -> int:
    try:
        with sqlite3.connect(db, timeout=1) as con:
            return int(con.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0])
    except sqlite3.Error:
        return 0


def test_kill_9_then_resume_recomputes_nothing_and_ends_identically(tmp_path):
    from zbgym.campaign.evaluate import KILL_AFTER_ENV

    args = [sys.executable, "-m", "zbgym.cli", "calibrate", *QUICK, "--tests", "drop,slip", "--json"]
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    killed = tmp_path / "killed"
    # The campaign kills itself (SIGKILL) right after storing its 11th evaluation, mid-stage.
    died = subprocess.run(args + ["--out", str(killed)], env={**env, KILL_AFTER_ENV: "11"}, capture_output=True)
    assert died.returncode == -signal.SIGKILL
    stored = _count(killed / "campaign.sqlite")
    total = 2 * 8 + 2 + 2  # the stages, their checks, the fit at the card's values
    assert stored == 11
    resumed = subprocess.run(args + ["--out", str(killed), "--resume"], env=env, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    r1 = json.loads(resumed.stdout)
    assert r1["evaluations"]["reused"] == stored and r1["evaluations"]["run"] == total - stored
    fresh = subprocess.run(args + ["--out", str(tmp_path / "fresh")], env=env, capture_output=True, text=True)
    r2 = json.loads(fresh.stdout)
    assert r1["parameters"] == r2["parameters"] and r1["tests"] == r2["tests"] and r1["fit"] == r2["fit"]


def test_dask_cluster_gives_the_local_result(tmp_path):
    distributed = pytest.importorskip("distributed")
    kw = dict(tests=("drop",), quick=True, batch=2, progress=False)
    local = calibrate(out=tmp_path / "local", workers=1, **kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote = calibrate(out=tmp_path / "dask", scheduler=cluster.scheduler_address, **kw)
    assert "Dask cluster" in remote["workers"]
    assert remote["parameters"] == local["parameters"] and remote["tests"] == local["tests"]


BAD = [
    (["--calibrator", "bogus"], "unknown calibrator 'bogus'"),
    (["--evals", "3"], "below gpbo's minimum of 4"),
    (["--calibrator", "rsm", "--evals", "5"], "below rsm's minimum"),
    (["--evals", "x"], "--evals must be a whole number"),
    (["--repose-evals", "5,1"], "needs at least 9 low-fidelity runs"),
    (["--repose-evals", "40"], "expects FAST,PAPER"),
    (["--range", "mu_r_pw=0.2,0.1"], "low must be below high"),
    (["--range", "mu_r_zz=0.1,0.2"], "unknown parameter"),
    (["--tests", "drop,spin"], "unknown tests"),
    (["--resume"], "holds no campaign"),
    (["--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler at tcp://127.0.0.1:9"),
]


@pytest.mark.parametrize("extra, message", BAD, ids=[m for _, m in BAD])
def test_bad_input_is_one_line_exit_2_before_any_run(extra, message, tmp_path, capsys):
    out = tmp_path / "never"
    rc, stdout, err = _cli(["calibrate", "--out", str(out), *extra], capsys)
    assert rc == 2 and message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (out / "campaign.sqlite").exists()


@pytest.mark.parametrize("text, message", [
    ("test,observable,value\ndrop,rebound_height_mm,abc\n", "line 2, column value"),
    ("test,cylinder_diameter_mm,observable,value\nrepose,40,angle_of_repose_deg,17\n"
     "repose,50,angle_of_repose_deg,18\n", "2 condition sets"),
    ("test,observable,value\n", "no rows"),
])
def test_bad_data_file_is_exit_2(text, message, tmp_path, capsys):
    f = tmp_path / "m.csv"
    f.write_text(text)
    rc, _, err = _cli(["calibrate", "--data", str(f), "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and message in err, err
    rc, _, err = _cli(["calibrate", "--data", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and "missing.csv" in err


def test_output_folder_with_another_campaign_is_refused(tmp_path, capsys):
    out = tmp_path / "c"
    assert _cli(["calibrate", *QUICK, "--tests", "drop", "--out", str(out)], capsys)[0] == 0
    rc, _, err = _cli(["calibrate", *QUICK, "--tests", "drop", "--seed", "1", "--out", str(out), "--resume"], capsys)
    assert rc == 2 and "different campaign" in err and "seed" in err


# -- failures and lost workers ----------------------------------------------------------------
def _die(task):
    os._exit(3)


def test_a_dead_worker_raises_worker_lost():
    with WorkerPool(2) as pool, pytest.raises(WorkerLost):
        list(pool.map(_die, [1, 2]))


def test_a_failed_evaluation_is_stored_retried_once_then_skipped(tmp_path):
    # A drop from 5 mm at a time step far beyond stability blows up, whatever the seed.
    store = CampaignStore(tmp_path / "s.sqlite")
    ev = Evaluator(store, WorkerPool(1))
    from zbgym.dem import EngineConfig

    kwargs = {"config": EngineConfig(time_step=5e-3)}
    rows = ev.run([make_task("drop", "zbgym/Drop-v0", kwargs, {"e_pw": 0.5}, seed=1)])
    assert rows[0]["status"] == "failed" and "time step" in rows[0]["error"]
    assert ev.counts == {"run": 2, "reused": 0, "failed": 2, "retried": 1, "lost": 0, "skipped": 1}
    assert len(store.rows()) == 2  # the failure and its retry, both kept


# -- the multi-fidelity repose stage ------------------------------------------------------------
def _surrogate_stage(env=surrogate_env.ENV_ID, target=17.559):
    varied = ("e_pp", "mu_s_pp", "mu_r_pp")
    return Stage("repose", varied, {k: DEFAULT_RANGES[k] for k in varied}, target, None, None, 5, {}, env=env)


def test_link_finds_a_constant_offset_and_a_real_slope():
    rng = np.random.default_rng(0)
    f = np.linspace(5, 20, 8)
    const = fit_link(f, f + 9 + 0.3 * rng.standard_normal(8), np.zeros(8))
    assert not const.fitted_slope and const.a == pytest.approx(9, abs=0.4)
    sloped = fit_link(f, 2 + 1.5 * f + 0.3 * rng.standard_normal(8), np.zeros(8))
    assert sloped.fitted_slope and sloped.b == pytest.approx(1.5, abs=0.1) and sloped.slope_p < 1e-3
    assert sloped.refused_slope is None
    # paper flat in fast (the default run's paper runs: b = -0.08 +- 0.19, far from 1): the
    # F-test rejects b = 1, but a slope not credibly positive is refused and the offset kept
    flat = fit_link(f, 22 + 0.0 * f + 0.8 * rng.standard_normal(8), np.zeros(8))
    assert flat.slope_p < 0.05 and not flat.fitted_slope and flat.b == 1.0
    assert flat.refused_slope is not None and flat.refused_slope[0] < 0.3
    assert flat.to_dict()["refused_slope"] == list(flat.refused_slope)
    # a weak but credible slope is kept
    weak = fit_link(f, 10 + 0.5 * f + 0.2 * rng.standard_normal(8), np.zeros(8))
    assert weak.fitted_slope and weak.b == pytest.approx(0.5, abs=0.1)


def test_a_consistent_repose_stage_is_checked_at_its_recommendation_and_goes_on_once_when_it_misses(tmp_path,
                                                                                                      monkeypatch):
    """At the file's own (fast) numerics no paper pile checks the stage: CHECK_PILES piles at
    the recommendation do; where they miss, they join the surface and the calibrator runs one
    budget more, then new piles (new seeds) check the new recommendation."""
    import zbgym.campaign.multifidelity as mf

    def stage_run(folder):
        (tmp_path / folder).mkdir()
        ev = Evaluator(CampaignStore(tmp_path / folder / "s.sqlite"), WorkerPool(1))
        # a file made at the fast numerics: its angle on the fast scale (the surrogate's 2-16.5 deg)
        return run_repose_stage(_surrogate_stage(target=10.0), "gpbo", 12, 0, 2, ev, {}, seed=0, seed_base=0,
                                consistent=True), ev

    res, _ = stage_run("a")
    check = res["check"]
    assert check["runs"] == mf.CHECK_PILES and check["fidelity"] == "fast" and check["extended"] == 0
    truth = surrogate_env.true_angle(res["parameters"], "fast")
    # on a surface it can learn, the piles confirm the recommendation, and read its true angle
    assert check["confirmed"] and check["mean"] == pytest.approx(truth, abs=3 * surrogate_env.SCATTER["fast"])
    assert res["low"]["runs"] == 12
    monkeypatch.setattr(mf, "_piles_missed", lambda *a: True)
    res, ev = stage_run("b")
    assert res["check"]["extended"] == 12 and res["low"]["runs"] == 24
    assert res["low"]["ok"] == 24 + mf.CHECK_PILES  # the first check's piles joined the surface
    seeds = sorted(r["seed"] for r in ev.store.rows())
    assert len(seeds) == len(set(seeds)) == 24 + 2 * mf.CHECK_PILES  # every pile at its own seed


@pytest.mark.parametrize("calibrator", ["gpbo", "rsm", "random"])
def test_multifidelity_stage_calibrates_on_the_paper_scale(calibrator, tmp_path):
    ev = Evaluator(CampaignStore(tmp_path / "s.sqlite"), WorkerPool(1))
    res = run_repose_stage(_surrogate_stage(), calibrator, 28, 6, 2, ev, {}, seed=0, seed_base=0)
    assert res["corrected"] and res["link"]["a"] == pytest.approx(surrogate_env.OFFSET, abs=1.0)
    truth = surrogate_env.true_angle(res["parameters"], "paper")
    assert truth == pytest.approx(17.559, abs=1.5)  # the fast optimum would be 9 deg off
    assert res["check"]["runs"] == 6 - 2 and res["check"]["mean"] == pytest.approx(17.559, abs=1.5)
    assert 0 < res["solution_set"]["fraction_of_box"] < 1


def test_discrepancy_term_is_fitted_and_a_varying_offset_stays_on_target(tmp_path):
    """paper - fast varies by +-4 deg with e_pp: the discrepancy term is fitted through the
    paper runs' residuals, and the calibrated point meets the target on the true paper scale,
    confirmed by its check. (The constant link alone also lands within 1 deg on this surrogate:
    this checks that the term works, not that it is needed.)"""
    ev = Evaluator(CampaignStore(tmp_path / "s.sqlite"), WorkerPool(1))
    res = run_repose_stage(_surrogate_stage(surrogate_env.TILTED_ENV_ID), "gpbo", 28, 10, 2, ev, {}, seed=0,
                           seed_base=0)
    assert res["discrepancy"] is not None
    truth = surrogate_env.true_angle(res["parameters"], "paper", surrogate_env.TILT)
    assert truth == pytest.approx(17.559, abs=1.0)
    assert res["check"]["confirmed"]


def test_without_paper_runs_the_stage_is_marked_uncorrected(tmp_path):
    ev = Evaluator(CampaignStore(tmp_path / "s.sqlite"), WorkerPool(1))
    res = run_repose_stage(_surrogate_stage(), "gpbo", 20, 0, 2, ev, {}, seed=0, seed_base=0)
    assert not res["corrected"] and res["link"] is None and res["check"] is None
    # calibrated against the fast bench: on the paper scale it is the offset too high
    assert surrogate_env.true_angle(res["parameters"], "paper") == pytest.approx(17.559 + 9, abs=1.5)


# -- export to LAMMPS (the LAMMPS run is in test_vs_lammps.py) ------------------------------------
def test_export_refuses_what_lammps_cannot_express(tmp_path, capsys):
    from zbgym.material import MaterialCard
    from zbgym.study import STUDY_CALIBRATED

    card = MaterialCard(dict(STUDY_CALIBRATED)).to_dict()
    card["contact_law"]["rolling"] = "C"
    f = tmp_path / "m.json"
    f.write_text(json.dumps(card))
    rc, _, err = _cli(["export", "lammps", str(f)], capsys)
    assert rc == 2 and "rolling type C" in err
    card["contact_law"]["rolling"] = "A"
    f.write_text(json.dumps(card))
    rc, out, _ = _cli(["export", "lammps", str(f)], capsys)
    assert rc == 0 and "pair_style granular" in out and "variable zb_wall string" in out
    # type A's limit mu_r R F_n: mu_roll = 2 mu_r between two granules, mu_r on the wall
    pair = next(line for line in out.splitlines() if line.startswith("pair_coeff"))
    wall = next(line for line in out.splitlines() if line.startswith("variable zb_wall"))
    # (rolling sds k gamma mu_roll, then twisting sds k gamma mu_twist with mu_twist = mu_r R)
    r = 0.5 * 5.127e-3
    roll, twist = pair.split(" rolling sds ")[1].split(" twisting sds ")
    assert roll.split()[2] == f"{2 * STUDY_CALIBRATED['mu_r_pp']:.10g}"
    assert twist.split()[2] == f"{STUDY_CALIBRATED['mu_r_pp'] * r:.10g}"
    roll_w = wall.rstrip('"').split(" rolling sds ")[1].split(" twisting sds ")[0]
    assert roll_w.split()[2] == f"{STUDY_CALIBRATED['mu_r_pw']:.10g}"


@pytest.mark.parametrize("content, message", [
    ("{", "not JSON"),
    ('{"format": "other"}', "not a zbgym material card"),
    ('{"format": "zbgym-material/1", "parameters": {"e_pw": 0.4}}', "lacks the parameters"),
    ('{"format": "zbgym-material/1", "parameters": {"e_pw": 2, "e_pp": 0.4, "mu_s_pw": 0.5, "mu_s_pp": 0.5, '
     '"mu_r_pw": 0.01, "mu_r_pp": 0.01}}', "e_pw = 2 is outside"),
])
def test_bad_material_card_is_exit_2(content, message, tmp_path, capsys):
    f = tmp_path / "m.json"
    f.write_text(content)
    rc, _, err = _cli(["bench", "drop", "--material", str(f)], capsys)
    assert rc == 2 and message in err, err


def test_vtk_time_series_of_a_drop(tmp_path):
    import xml.etree.ElementTree as ET

    import meshio

    from zbgym.benches import drop
    from zbgym.vtk import record

    with record(tmp_path, every=1e-4, name="drop") as rec:
        result = drop.run(conditions={"drop_height_mm": 40})
    pvd = ET.parse(tmp_path / "drop.pvd").getroot()
    steps = [(float(d.get("timestep")), d.get("file")) for d in pvd.iter("DataSet")]
    times = [t for t, _ in steps]
    assert len(steps) == len(rec.frames) > 5 and times == sorted(times) and len(set(times)) == len(times)
    assert 'format="binary"' in (tmp_path / steps[0][1]).read_text(errors="replace")  # not ASCII
    z = []
    for _, f in steps:
        frame = meshio.read(tmp_path / f)
        assert len(frame.points) == 1
        assert frame.point_data["radius"][0] == pytest.approx(result.details["diameter_mm"] / 2e3)
        z.append(frame.points[0, 2])
    r = result.details["diameter_mm"] / 2e3
    assert z[0] == pytest.approx(0.040 + r, rel=1e-3)  # released 40 mm above the sheet
    assert min(z) < r  # pressed into the sheet at the impact
    # The sheet, a fixed plane: written once, as a square at the plane's height
    walls = [d.get("file") for d in ET.parse(tmp_path / "drop_walls.pvd").getroot().iter("DataSet")]
    assert len(walls) == 1
    sheet = meshio.read(tmp_path / walls[0])
    assert len(sheet.cells_dict["triangle"]) == 2 and np.ptp(sheet.points[:, 2]) < 1e-12


def test_vtk_of_every_bench_for_the_final_check_runs(tmp_path):
    from zbgym.study import STUDY_CALIBRATED
    from zbgym.vtk import write_bench_series

    out = write_bench_series(tmp_path, dict(STUDY_CALIBRATED), fidelity="tiny")
    assert set(out) == {"drop", "slip", "roll", "repose"}
    for pvd in out.values():
        text = Path(pvd).read_text()
        files = re.findall(r'file="([^"]+)"', text)
        assert len(files) >= 2 and all((Path(pvd).parent / f).exists() for f in files)


_SLEEPER = '''
import os, sys, time
from pathlib import Path

def sleep_task(folder):
    Path(folder, str(os.getpid())).write_text("")
    time.sleep(120)
    return 0

if __name__ == "__main__":
    from zbgym.pool import exit_on_sigterm, run_tasks
    exit_on_sigterm()
    for _ in run_tasks(sleep_task, [sys.argv[1]] * 2, workers=2):
        pass
'''


def _children(pid: int) -> list[int]:
    """The live child processes of `pid` (Linux /proc)."""
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        out += [int(t) for t in text]
    return out


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["kill", "kill -9"])
def test_a_killed_caller_leaves_none_of_its_processes(sig, tmp_path):
    # `kill` reaches the command's process only; its pool must not leave workers running on,
    # nor, after kill -9 (which the command cannot catch), multiprocessing's resource tracker.
    (tmp_path / "sleeper.py").write_text(_SLEEPER)
    pids = tmp_path / "pids"
    pids.mkdir()
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.Popen([sys.executable, str(tmp_path / "sleeper.py"), str(pids)], env=env)
    try:
        deadline = time.time() + 60
        while len(list(pids.iterdir())) < 2 and time.time() < deadline:
            time.sleep(0.2)
        workers = [int(p.name) for p in pids.iterdir()]
        assert len(workers) == 2, "the workers did not start"
        family = set(_children(proc.pid)) | set(workers)  # the workers and the resource tracker
        assert set(workers) <= family and len(family) >= 3
        proc.send_signal(sig)
        assert proc.wait(timeout=30) in (128 + sig, -sig)
    finally:
        if proc.poll() is None:
            proc.kill()

    def alive(pid):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True

    deadline = time.time() + 15
    while any(alive(p) for p in family) and time.time() < deadline:
        time.sleep(0.2)
    assert not [p for p in family if alive(p)]
