"""Drivers that launch YADE: ``python -m analysis.drivers.study`` and ``python -m analysis.drivers.bench``."""
