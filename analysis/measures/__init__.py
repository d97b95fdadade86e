"""Measures and fits on runs: energy terms, pressures, steady flow, the ODE along a run, fits and their errors."""
