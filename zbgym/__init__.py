"""zbgym: DEM calibration of Sichuan pepper granules."""
__version__ = "0.1.0"
