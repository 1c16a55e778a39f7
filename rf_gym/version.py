"""rf_gym's version (a training cache key, and what ``setup.cfg`` reads)."""

__version__ = "0.6.0"
