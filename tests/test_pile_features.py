"""The pile-information estimators (zbgym.diagnosis.pile_features) against known Gaussian
features: the per-pile discrimination, its small-sample correction, what a redundant feature
adds (nothing), and the shared-seed correlation."""
import numpy as np
import pandas as pd
import pytest

from zbgym.diagnosis.pile_features import FEATURES, discrimination, summarise


def test_discrimination_recovers_a_known_distance():
    rng = np.random.default_rng(0)
    cov = np.array([[1.0, 0.6], [0.6, 2.0]])
    delta = np.array([0.8, -0.5])
    truth = float(delta @ np.linalg.solve(cov, delta))
    estimates = []
    for _ in range(400):  # small samples, as a study has: the corrected mean must be unbiased
        a = rng.multivariate_normal(delta, cov, size=10)
        b = rng.multivariate_normal([0, 0], cov, size=10)
        estimates.append(discrimination(a, b))
    raw, corr = np.mean(estimates, axis=0)
    assert raw > 1.5 * truth  # the raw estimate is biased high at 10 piles a model
    assert corr == pytest.approx(truth, rel=0.12)


def test_redundant_feature_adds_nothing_and_an_independent_one_adds_its_share():
    rng = np.random.default_rng(1)
    n = 4000
    angle_a, angle_b = rng.normal(1.0, 1.0, n), rng.normal(0.0, 1.0, n)
    copy_a, copy_b = 2 * angle_a + 0.01 * rng.normal(size=n), 2 * angle_b + 0.01 * rng.normal(size=n)
    alone = discrimination(angle_a[:, None], angle_b[:, None])[1]
    with_copy = discrimination(np.c_[angle_a, copy_a], np.c_[angle_b, copy_b])[1]
    assert alone == pytest.approx(1.0, abs=0.08)
    assert with_copy == pytest.approx(alone, abs=0.05)
    other_a, other_b = rng.normal(1.0, 1.0, n), rng.normal(0.0, 1.0, n)  # independent, as informative
    assert discrimination(np.c_[angle_a, other_a], np.c_[angle_b, other_b])[1] == pytest.approx(2.0, abs=0.15)


def test_too_few_piles_for_the_features_is_refused():
    with pytest.raises(ValueError, match="need more than"):
        discrimination(np.zeros((2, 3)), np.ones((2, 3)))


def _piles(rho, n=400, seed=2):
    rng = np.random.default_rng(seed)
    common = rng.normal(size=n)
    rows = []
    for model, shift in (("none", 0.0), ("c", 1.5)):
        own = rng.normal(size=n)
        angle = 12 + shift + np.sqrt(rho) * common + np.sqrt(1 - rho) * own
        for s in range(n):
            # a cone of fixed volume: the height follows the angle, the radius against it
            rows.append({"model": model, "seed": s, "angle_deg": angle[s], "pile_height_mm": 10 + 0.8 * angle[s] + 0.05 * rng.normal(),
                         "pile_radius_mm": 40 - 0.5 * angle[s] + 0.3 * rng.normal()})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("rho", [0.0, 0.6])
def test_summarise_reads_the_shared_seed_correlation(rho):
    res = summarise(_piles(rho))
    c = res["candidates"]["c"]
    assert c["angle_correlation_shared_seeds"] == pytest.approx(rho, abs=0.1)
    assert c["crn_gain"] == pytest.approx(1 / (1 - rho), rel=0.3)
    # features that only echo the angle add next to nothing to a pile's discrimination
    assert c["worth_all"] == pytest.approx(1.0, abs=0.15)
    assert set(res["features"]["none"]) == set(FEATURES)
    assert res["within_reference_correlation"]["pile_height_mm"] > 0.99
    assert c["angle_sd_ratio"] == pytest.approx(1.0, abs=0.1) and c["equal_scatter_p"] > 0.01


def test_summarise_tells_a_wider_scatter():
    piles = _piles(0.0)
    wide = piles["model"] == "c"
    piles.loc[wide, "angle_deg"] = 13.5 + 2.0 * (piles.loc[wide, "angle_deg"] - 13.5)
    c = summarise(piles)["candidates"]["c"]
    assert c["angle_sd_ratio"] == pytest.approx(2.0, rel=0.1) and c["equal_scatter_p"] < 1e-6
