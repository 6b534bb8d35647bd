"""The sim-to-real diagnosis: where the gap between the sphere model and a measurement file
lies, which unmodelled effect closes it, and by how much (docs/diagnosis.md).

    from zbgym.diagnosis import diagnose
    from zbgym.measurements import load_measurements
    result = diagnose(load_measurements("measured.csv"), quick=True, workers=2, out_dir="diag")
    result["verdict"], result["ranking"][0]

1. Where: the sphere model calibrated on the file (one contact parameter per test, the rest
   at the study's values); standardized residuals per condition, lack of fit per test,
   residual trends against each condition, the repeats' spread against the model's, fitted
   parameters at the edge of the searched range.
2. Which: each effect added and recalibrated (its strength, shared by all tests, and every
   test's parameter), scored by the likelihood-ratio statistic against the sphere; the
   threshold is the 95 % quantile of the largest statistic over all candidates under the
   fitted sphere model (parametric bootstrap), and an effect must also predict left-out
   conditions better than the sphere. Ties (likelihood ratio below 20) are named with the
   condition that would separate them. A costly test (the repose) is simulated sequentially
   (zbgym.diagnosis.sequential): the sphere's piles first, then a candidate's only while its
   bound, the most its statistic could be, can still change the verdict; the threshold is the
   bootstrap's for the rule as run.
3. How far: lack of fit and held-out error before and after, the strength with its
   profile-likelihood interval, both read from the winner's surfaces refined with strength
   nodes at the estimate and the interval's ends; the interval then widened by the surfaces'
   own Monte Carlo error (refits on bootstrap samples of their runs, stats.surface_interval).
"""
from __future__ import annotations

from .procedure import (DEFAULT_TESTS, SUPPORTED_TESTS, candidate_effects, check_inputs, diagnose, p_value_any,
                       plan_diagnosis, screen, verdict_notes)

__all__ = ["DEFAULT_TESTS", "SUPPORTED_TESTS", "candidate_effects", "check_inputs", "diagnose", "p_value_any",
           "plan_diagnosis", "screen", "verdict_notes"]
