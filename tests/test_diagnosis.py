"""The diagnosis end to end on synthetic files: verdicts, the command's input checks, the
refined strength, workers and a Dask cluster, the plan, the null check."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats as st

from zbgym.cli import main
from zbgym.diagnosis import diagnose
from zbgym.measurements import write_measurements
from zbgym.synth import synthesize


# ---------------------------------------------------------------- end to end

EFFECTS = ["restitution_speed", "air_drag", "size_spread"]  # one random effect; a clump's runs cost more


@pytest.fixture(scope="module")
def runs_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("runs")


def test_diagnose_names_a_strong_effect_and_its_strength(runs_cache):
    table = synthesize({"restitution_speed": 0.8}, ("drop",), repeats=5, seed=3)
    r = diagnose(table, effects=EFFECTS, quick=True, cache_dir=runs_cache, progress=False)
    assert r["verdict"] == "restitution_speed"
    top = r["ranking"][0]
    assert top["effect"] == "restitution_speed" and top["statistic"] > r["threshold"]
    assert top["strength_interval"][0] - 0.03 <= 0.8 <= top["strength_interval"][1] + 0.03
    assert top["gap_reduction"] > 0.7
    assert r["gap_before"]["tests"]["drop"]["passes_lack_of_fit"] is False
    assert r["gap_after"]["tests"]["drop"]["passes_lack_of_fit"] is True
    assert r["located"] and all(abs(x["residual"]) > 2 for x in r["located"])
    assert r["p_value_any"] <= 0.05  # beyond the threshold: in the bootstrap's 5 % tail


def test_diagnose_says_none_for_the_sphere_model(runs_cache):
    table = synthesize({}, ("drop",), repeats=5, seed=4)
    r = diagnose(table, effects=EFFECTS, quick=True, cache_dir=runs_cache, progress=False)
    assert r["verdict"] == "none"
    # Below the threshold, the family-wise p is at least the level's 5 % (the threshold is that
    # quantile of the same draws).
    assert r["ranking"][0]["statistic"] <= r["threshold"] and r["p_value_any"] >= 0.05
    assert r["where"]["tests"]["drop"]["value"] == pytest.approx(0.437, abs=0.01)  # e_pw found again
    assert r["gap_before"]["tests"]["drop"]["passes_lack_of_fit"]


def test_diagnose_command_rejects_bad_input_before_any_run(tmp_path, capsys):
    good = tmp_path / "m.csv"
    good.write_text("test,drop_height_mm,observable,value\ndrop,40,rebound_height_mm,5.0\n"
                    "drop,80,rebound_height_mm,9.0\n")
    other = tmp_path / "other"
    other.mkdir()
    (other / "input.json").write_text(json.dumps({"file": "x.csv", "sha256": "0", "options": {}}))
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    bad = tmp_path / "bad.csv"
    bad.write_text("test,observable,value\ndrop,rebound_height_mm,-1\n")
    pile = tmp_path / "pile.csv"
    pile.write_text("test,observable,value\nrepose,angle_of_repose_deg,17.5\n")
    for argv, message in [
        ([str(pile)], "repose is diagnosed when asked"),
        ([str(good), "--tests", "drop,bounce"], "does not cover test 'bounce'"),
        ([str(good), "--tests", "roll"], "test 'roll' has no rows in the file"),
        ([str(pile), "--tests", "repose", "--fidelity", "rough"], "unknown repose fidelity 'rough'"),
        ([str(bad)], "bad.csv, line 2, column value"),
        ([str(good), "--effects", "shape,gravity"], "unknown effect 'gravity'"),
        ([str(good), "--out", str(other)], "holds another diagnosis"),
        ([str(good), "--out", str(busy)], "is not empty and holds no diagnosis"),
        ([str(good), "--budget", "10"], "more than --budget 10"),
        ([str(good), "--noise-sd", "drop=0"], "noise sd of drop must be a number > 0"),
        ([str(good), "--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler at tcp://127.0.0.1:9"),
    ]:
        out = argv if "--out" in argv else argv + ["--out", str(tmp_path / "fresh")]
        assert main(["diagnose", *out]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and err.count("\n") == 1
    assert not (tmp_path / "fresh" / "runs").exists() or not any((tmp_path / "fresh" / "runs").iterdir())


def test_the_strength_interval_is_resolved_below_the_grids_step():
    # A profile pinned far more tightly than the grid's step: the interval's ends lie where
    # the profile crosses the cut between grid points, not on the grid (which gave a width of 0).
    from zbgym.diagnosis.stats import profile_interval

    grid = np.linspace(0, 1, 41)
    s0, width = 0.3123, 0.004  # the exact 95 % half-width of the parabola below
    ll = lambda s: -0.5 * st.chi2.ppf(0.95, 1) * ((s - s0) / width) ** 2  # noqa: E731
    cut = -0.5 * st.chi2.ppf(0.95, 1)
    lo, hi = profile_interval(grid, ll(grid), s0, 0.0, cut)
    # Interpolated in the root deviance, a quadratic profile's ends come out exact.
    assert (lo, hi) == (pytest.approx(s0 - width, abs=1e-12), pytest.approx(s0 + width, abs=1e-12))
    # A broad profile, and one whose peak is not quadratic (|s - s0|^3): ends between grid points.
    lo, hi = profile_interval(grid, ll(grid) / 400, s0, 0.0, cut)
    assert (lo, hi) == (pytest.approx(s0 - 20 * width, abs=1e-12), pytest.approx(s0 + 20 * width, abs=1e-12))
    cubic = lambda s: cut * (abs(s - s0) / 0.1) ** 3  # noqa: E731
    lo, hi = profile_interval(grid, cubic(grid), s0, 0.0, cut)
    assert (lo, hi) == (pytest.approx(s0 - 0.1, abs=0.002), pytest.approx(s0 + 0.1, abs=0.002))
    # At the grid's ends the interval stops there.
    lo, hi = profile_interval(grid, ll(grid) / 1e6, s0, 0.0, -0.5 * st.chi2.ppf(0.95, 1))
    assert (lo, hi) == (0.0, 1.0)


def test_the_winners_strength_is_refined_off_the_quick_grid(tmp_path, monkeypatch):
    # Air drag at 0.067 on drop and roll pins its strength to +-0.003, far finer than the
    # quick grid's strength nodes (0, 0.5, 1): interpolated between them the surfaces read
    # 0.115 with an interval that misses the truth. With nodes added at the estimate and
    # the interval's ends the interval holds it, and the verdict and statistic stay.
    import zbgym.diagnosis.procedure as dg

    truth = 0.0667
    table = synthesize({"air_drag": truth}, ("drop", "roll"), repeats=5, seed=3023)
    run = lambda: diagnose(table, effects=["air_drag"], quick=True, cache_dir=tmp_path, progress=False)  # noqa: E731
    monkeypatch.setattr(dg, "REFINE_ROUNDS", 0)
    grid = run()["ranking"][0]
    monkeypatch.undo()
    refined = run()
    top = refined["ranking"][0]
    lo, hi = grid["strength_interval"]
    assert grid["strength_nodes_added"] == [] and not lo <= truth <= hi and lo > truth + 0.03
    lo, hi = top["strength_interval"]
    assert refined["verdict"] == "air_drag" and top["statistic"] == grid["statistic"]
    assert lo <= truth <= hi and hi - lo < 0.01
    assert top["strength_nodes_added"] and min(abs(s - truth) for s in top["strength_nodes_added"]) < 0.01
    assert top["statistic_refined"] > top["statistic"] - 1.0  # the refined surfaces fit no worse
    assert top["heldout_better_screening"] is True and top["heldout_better"] is True and not refined["notes"]
    # Where the refined surfaces predict the held-out conditions no better than the sphere,
    # the verdict stands (the screening's check passed) and a note says so.
    refine, scored, state = dg._refine_strength, dg._scored, {"refined": False}

    def refine_then_flag(*args, **kw):
        out = refine(*args, **kw)
        state["refined"] = True
        return out

    def scored_worse_once_refined(*args, **kw):
        out = scored(*args, **kw)
        return {**out, "heldout_better": False} if state["refined"] else out

    monkeypatch.setattr(dg, "_refine_strength", refine_then_flag)
    monkeypatch.setattr(dg, "_scored", scored_worse_once_refined)
    flagged = run()
    assert flagged["verdict"] == "air_drag" and flagged["ranking"][0]["heldout_better_screening"] is True
    assert len(flagged["notes"]) == 1 and "no better" in flagged["notes"][0] and "screening" in flagged["notes"][0]


def _runs(folder):
    import pandas as pd

    return {f.stem: pd.read_csv(f).sort_values("key").reset_index(drop=True) for f in sorted(folder.glob("*.csv"))}


def test_a_diagnosis_spawns_its_workers_once_and_gives_the_in_process_numbers(tmp_path, monkeypatch):
    # Drop and roll are two sweeps (and a winner's refinement more): each used to spawn its
    # own processes. One pool serves them all now; the runs, so the numbers, are those of one
    # process.
    import zbgym.pool as zp

    spawned = []
    real = zp.ProcessPoolExecutor
    monkeypatch.setattr(zp, "ProcessPoolExecutor", lambda *a, **k: spawned.append(1) or real(*a, **k))
    table = synthesize({}, ("drop", "roll"), repeats=5, seed=4)
    kw = dict(effects=["air_drag"], quick=True, progress=False)
    pooled = diagnose(table, workers=2, cache_dir=tmp_path / "two", **kw)
    assert len(spawned) == 1
    alone = diagnose(table, workers=1, cache_dir=tmp_path / "one", **kw)
    assert len(spawned) == 1
    two, one = _runs(tmp_path / "two"), _runs(tmp_path / "one")
    assert set(two) == {"drop", "roll"} and all(len(two[t]) > 100 for t in two)
    for t in two:
        assert two[t]["key"].tolist() == one[t]["key"].tolist()
        assert np.array_equal(two[t]["value"].to_numpy(), one[t]["value"].to_numpy())
    assert pooled["ranking"][0]["statistic"] == alone["ranking"][0]["statistic"]
    assert pooled["threshold"] == alone["threshold"]


def test_a_diagnosis_on_a_dask_cluster_gives_the_local_result(tmp_path):
    distributed = pytest.importorskip("distributed")
    table = synthesize({"air_drag": 0.8}, ("drop",), repeats=5, seed=5)
    kw = dict(effects=["air_drag"], quick=True, progress=False)
    local = diagnose(table, workers=1, cache_dir=tmp_path / "local", **kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote = diagnose(table, scheduler=cluster.scheduler_address, cache_dir=tmp_path / "dask", **kw)
        from zbgym.pool import WorkerPool

        with WorkerPool(scheduler=cluster.scheduler_address) as pool:
            assert pool.slots == 2  # a sequential round is sized to the cluster's worker threads
    assert WorkerPool(3).slots == 3
    assert local["verdict"] == remote["verdict"] == "air_drag"
    for key in ("statistic", "strength", "strength_interval", "strength_nodes_added"):
        assert remote["ranking"][0][key] == local["ranking"][0][key]


def test_the_plan_counts_a_diagnosiss_runs_and_prices_the_missing_ones_from_the_cache(tmp_path, capsys):
    import pandas as pd

    from zbgym.diagnosis import plan_diagnosis

    table = synthesize({}, ("drop",), repeats=5, seed=4)
    kw = dict(effects=["air_drag", "size_spread"], quick=True)
    from zbgym.diagnosis.cost import table_price

    # From nothing: every run priced by the shipped table of run times (a drop of a sphere).
    cold = plan_diagnosis(table, cache_dir=tmp_path / "absent", **kw)
    assert cold["cached"] == 0 and cold["unpriced_runs"] == 0 and cold["priced_by_table"] == cold["to_run"] == cold["runs"]
    drop_price = table_price("drop", False, "fast")
    assert drop_price > 0 and cold["estimated_core_seconds"] == pytest.approx(cold["runs"] * drop_price, rel=1e-9)
    r = diagnose(table, cache_dir=tmp_path, progress=False, **kw)
    assert r["verdict"] == "none"  # no refinement: the diagnosis made exactly the plan's runs
    done = pd.read_csv(tmp_path / "drop.csv")
    warm = plan_diagnosis(table, cache_dir=tmp_path, workers=2, **kw)
    assert warm["runs"] == r["runs"] == len(done) and warm["cached"] == warm["runs"] and warm["to_run"] == 0
    assert warm["spent_core_seconds"] == pytest.approx(done["seconds"].sum(), rel=1e-12)
    assert warm["estimated_core_seconds"] == 0.0

    # Take out every other run, and all of size spread's at one height: each missing run is
    # priced at the median time of the runs left of its effect at its height, or failing that
    # of its effect at any height.
    gone = (np.arange(len(done)) % 2 == 1) | (done["effects"].str.contains("size_spread")
                                              & (done["drop_height_mm"] == 40.0))
    done[~gone].to_csv(tmp_path / "drop.csv", index=False)
    left = done[~gone].assign(effect=done["effects"].map(lambda e: ",".join(json.loads(e)) or "none"))
    expected = 0.0
    for _, row in done[gone].iterrows():
        effect = ",".join(json.loads(row["effects"])) or "none"
        peers = left[(left["effect"] == effect) & (left["drop_height_mm"] == row["drop_height_mm"])]
        expected += float((peers if len(peers) else left[left["effect"] == effect])["seconds"].median())
    part = plan_diagnosis(table, cache_dir=tmp_path, workers=2, **kw)
    assert part["cached"] == (~gone).sum() and part["to_run"] == gone.sum() and part["unpriced_runs"] == 0
    assert part["priced_by_table"] == 0  # every missing run has a cached peer
    assert part["estimated_core_seconds"] == pytest.approx(expected, rel=1e-9)
    assert part["estimated_seconds_at_least"] == pytest.approx(expected / 2, rel=1e-9)

    # The command: the same figures, nothing simulated, no folder made.
    path = tmp_path / "m.csv"
    write_measurements(table, path)
    out = tmp_path / "fresh"
    assert main(["diagnose", str(path), "--effects", "air_drag,size_spread", "--quick", "--plan", "--json",
                 "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"{c} is not JSON"))
    assert printed["runs"] == warm["runs"] and printed["cached"] == 0 and not out.exists()
    assert all(row["priced_by_table"] == row["runs"] and row["unpriced"] == 0 for row in printed["per_effect"])
    assert printed["estimated_core_seconds"] == pytest.approx(printed["runs"] * drop_price, rel=1e-9)
    assert {row["effect"] for row in printed["per_effect"]} == {"none", "air_drag", "size_spread"}


@pytest.mark.parametrize("source", ["bench", "surface"])
def test_the_null_check_draws_reproducible_p_values(runs_cache, source):
    from zbgym.diagnosis.nullcheck import null_check

    kw = dict(tests=("drop",), cache_dir=runs_cache, progress=False, effects=EFFECTS)
    results, summary = null_check(4, source, **kw)
    again, _ = null_check(4, source, **kw)
    assert results["p_value_any"].between(0, 1).all() and len(results) == 4
    assert results["p_value_any"].tolist() == again["p_value_any"].tolist()
    assert summary["none_p_values"]["cases"] == 4
    # The quick sphere surface at the study's e_pw against direct runs there: interpolation only,
    # on the rebound's root (0.03 standard errors at most; on the rebound itself 0.26).
    assert np.all(np.abs(summary["surface_minus_bench_se"]["drop"]) < 0.1)


def test_the_null_check_refuses_what_it_cannot_draw():
    from zbgym.diagnosis.nullcheck import null_check

    with pytest.raises(ValueError, match="source"):
        null_check(2, "lab")
    with pytest.raises(ValueError, match="deterministic"):
        null_check(2, "bench", tests=("repose",))
    with pytest.raises(ValueError, match="files"):
        null_check(0)


def test_a_budget_in_core_seconds_refuses_a_dearer_plan_before_any_run(tmp_path, capsys):
    # --budget 2h is a price; the plan's (every run priced by the shipped table, a clump's pile
    # dearer than a sphere's) above it is one line and exit 2, before any folder is made.
    from zbgym.diagnosis.cost import table_price

    assert table_price("repose", True, "fast") == table_price("repose", True, "fast-stiff") > table_price("repose", False, "fast")
    path = tmp_path / "m.csv"
    write_measurements(synthesize({}, ("drop",), repeats=5, seed=4), path)
    out = tmp_path / "d"
    assert main(["diagnose", str(path), "--quick", "--effects", "air_drag", "--budget", "0.01s", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "priced at about" in err and "more than --budget 0.01 core-s" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    for bad in ("0s", "2 days", "-1"):
        assert main(["diagnose", str(path), "--budget", bad, "--out", str(out)]) == 2
        assert "--budget must be a whole number of bench runs >= 1 or a price > 0" in capsys.readouterr().err
    assert main(["diagnose", str(path), "--quick", "--effects", "air_drag", "--budget", "2h", "--plan", "--json",
                 "--out", str(out)]) == 0
    assert json.loads(capsys.readouterr().out)["estimated_core_seconds"] < 7200


def test_the_sequential_plan_prices_its_first_round_and_its_worst_case(tmp_path, capsys):
    """A repose file at two cylinders, two candidates: the first round is the sphere's piles
    (3 parameter nodes x 3 seeds x 2 cylinders), the worst case every candidate's as well; each
    pile priced by the shipped table, scaled by its granules against the preset's fill."""
    from zbgym.benches.repose import FIDELITIES, fill_count
    from zbgym.diagnosis import plan_diagnosis
    from zbgym.diagnosis.cost import table_price
    from zbgym.measurements import read_measurements

    table = read_measurements(["test,cylinder_diameter_mm,fill_height_mm,lift_speed_mm_s,observable,value,repeat"]
                              + [f"repose,{d},61.3,2,angle_of_repose_deg,{v},{r}" for d in (40, 50)
                                 for r, v in enumerate((12.1, 13.0, 12.6))], "p.csv")
    kw = dict(effects=["rolling_type_c", "size_spread"], quick=True, tests=["repose"])
    p = plan_diagnosis(table, **kw)
    assert p["design"] == "sequential" and p["first_round"]["runs"] == 18
    # The sphere: 3 mu_r_pp nodes x 3 seeds x 2 cylinders; a candidate 2 seeds per node
    # (Calibrated.candidate_seeds): type C at two strength nodes (not nested), the size spread
    # at its top node (the sphere is its 0).
    assert p["runs"] == 18 + 24 + 12
    costs = p["costs"]
    assert set(costs.loc[costs["sequential"] == "first round", "effect"]) == {"none"}
    per_pile = {d: table_price("repose", False, "paper") * fill_count(61.3, d) / FIDELITIES["paper"]["n_granules"]
                for d in (40.0, 50.0)}
    assert p["first_round"]["estimated_core_seconds"] == pytest.approx(9 * (per_pile[40.0] + per_pile[50.0]), rel=1e-9)
    full = plan_diagnosis(table, design="full", **kw)
    assert full["design"] == "full" and "first_round" not in full and full["runs"] == p["runs"]
    # Expected: a file of no effect opens a candidate with probability 1 - LEVEL (the first
    # round's threshold is the largest bound's bootstrap quantile), at most the dearest; one
    # that shows an effect opens its piles: type C at 2 strengths x 3 nodes x 2 seeds, twice
    # the size spread's.
    first, worst = p["first_round"]["estimated_core_seconds"], p["estimated_core_seconds"]
    e = p["expected"]
    per = {k: v - first for k, v in e["if_effect_core_seconds"].items()}
    assert per["rolling_type_c"] == pytest.approx(12 * (per_pile[40.0] + per_pile[50.0]), rel=1e-9)
    assert per["size_spread"] == pytest.approx(per["rolling_type_c"] / 2, rel=1e-9)
    assert first + sum(per.values()) == pytest.approx(worst, rel=1e-9)
    assert e["if_none_core_seconds"] == pytest.approx(first + 0.05 * per["rolling_type_c"], rel=1e-9)
    assert first < e["if_none_core_seconds"] < min(e["if_effect_core_seconds"].values()) <= worst
    # A budget between the two admits the sequential design and refuses the full one.
    budget = 1.5 * p["first_round"]["estimated_core_seconds"]
    assert plan_diagnosis(table, core_budget=budget, **kw)["first_round"]["runs"] == 18
    with pytest.raises(ValueError, match="core-s"):
        plan_diagnosis(table, core_budget=budget, design="full", **kw)
    path = tmp_path / "p.csv"
    write_measurements(table, path)
    assert main(["diagnose", str(path), "--tests", "repose", "--effects", "rolling_type_c,size_spread", "--quick",
                 "--plan", "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "sequential design: its first round" in out and "if needed" in out
    assert "expected: a file of no effect about" in out and "rolling_type_c" in out.split("expected:")[1]
    assert main(["diagnose", str(path), "--tests", "repose", "--design", "neither", "--plan"]) == 2


def test_the_price_labels_a_cards_own_effect_as_the_base_model_not_a_candidate():
    """With a material card's effect on in every run (diagnose --material), the card's own
    model is the row "none" (the sequential design's first round) and each candidate its name."""
    import dataclasses

    from zbgym.diagnosis.cost import plan_costs
    from zbgym.diagnosis.procedure import check_inputs
    from zbgym.measurements import read_measurements

    table = read_measurements(["test,cylinder_diameter_mm,fill_height_mm,lift_speed_mm_s,observable,value,repeat"]
                              + [f"repose,40,61.3,2,angle_of_repose_deg,{v},{r}" for r, v in enumerate((12.1, 13.0))],
                              "p.csv")
    plan = check_inputs(table, ["rolling_type_c"], quick=True, tests=["repose"], sequential=True)[-1]
    carded = dataclasses.replace(plan, base_effects={"size_spread": 0.5})
    assert list(plan_costs(carded)["effect"]) == list(plan_costs(plan)["effect"]) == ["none", "rolling_type_c"]


@pytest.mark.slow  # 54 small piles and two drop surfaces: 3-8 min on 2 cores
def test_the_sequential_design_simulates_the_piles_of_the_candidates_that_can_change_the_verdict(tmp_path):
    """A drop file with air drag and a repose file of small piles (at `tiny` numerics, a few
    seconds each): the drop alone puts air drag's bound far above the threshold, so its piles
    are made; size spread's bound then stays below air drag's statistic and its piles are not.
    The full design on the same cache makes them too, names the same effect, and its threshold
    is at most the sequential rule's."""
    import pandas as pd

    from zbgym.measurements import read_measurements

    drop = synthesize({"air_drag": 0.8}, ("drop",), repeats=5, seed=5)
    rng = np.random.default_rng(0)
    piles = read_measurements(["test,cylinder_diameter_mm,fill_height_mm,lift_speed_mm_s,observable,value,repeat"]
                              + [f"repose,{d},30,40,angle_of_repose_deg,{abs(rng.normal(0.5, 0.3)):.3f},{r}"
                                 for d in (26, 30) for r in range(5)], "p.csv")
    table = pd.concat([drop, piles], ignore_index=True)
    kw = dict(effects=["air_drag", "size_spread"], quick=True, tests=["drop", "repose"], fidelity="tiny",
              cache_dir=tmp_path, progress=False)
    r = diagnose(table, **kw)
    assert r["design"] == "sequential" and r["verdict"] == "air_drag" and r["settled"]
    assert r["rounds"][0]["simulated"] == [] and r["rounds"][0]["open"][0] == "air_drag"
    assert r["rounds"][-1]["simulated"] == ["air_drag"]
    made = pd.read_csv(tmp_path / "repose.csv")
    assert set(made["effects"]) == {"{}", json.dumps({"air_drag": 1.0})}  # the sphere's and air drag's piles only
    spread = next(x for x in r["ranking"] if x["effect"] == "size_spread")
    assert spread["statistic_is_bound"] and not spread["simulated_in_every_test"] and spread["p_value"] is None
    assert spread["statistic"] < next(x for x in r["ranking"] if x["effect"] == "air_drag")["statistic"]
    # 3 parameter nodes x 2 cylinders: the sphere's 3 seeds each, air drag's 2 (Calibrated.candidate_seeds)
    assert len(made) == 18 + 12
    full = diagnose(table, design="full", **kw)
    assert full["verdict"] == "air_drag" and full["threshold"] <= r["threshold"] + 1e-9
    assert len(pd.read_csv(tmp_path / "repose.csv")) == 18 + 2 * 12  # size spread's piles too
    assert full["runs_full_design"] == r["runs_full_design"]
