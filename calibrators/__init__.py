"""Calibrators that compete on sample efficiency, behind one ask/tell interface."""
from .base import Calibrator, Recommendation
from .driver import calibrate, space_of
from .gp import GPBO
from .grid import GridCurveFit
from .random_search import RandomSearch
from .rsm import CCDRSM, central_composite, fit_quadratic

CALIBRATORS = {c.name: c for c in (GridCurveFit, CCDRSM, GPBO, RandomSearch)}

__all__ = ["CALIBRATORS", "CCDRSM", "Calibrator", "GPBO", "GridCurveFit", "RandomSearch",
           "Recommendation", "calibrate", "central_composite", "fit_quadratic", "space_of"]
