"""The calibration campaign behind `zbgym calibrate`: stages, driver, the multi-fidelity repose
stage, the SQLite store, the report and the material card (see campaign.py)."""
from .campaign import BUDGET, DEFAULT_CALIBRATOR, REPOSE_BUDGET, calibrate, check
from .store import CampaignStore, StoreMismatch

__all__ = ["BUDGET", "DEFAULT_CALIBRATOR", "REPOSE_BUDGET", "CampaignStore", "StoreMismatch", "calibrate", "check"]
