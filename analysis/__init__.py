"""silo-dem's host side: read YADE run folders of flat-bottomed silo discharges, fit them, hold them
against the paper's theory, draw the figures and write the report; ``silo-analysis`` is its command.

    silo-analysis analyse results/runs --out results/analysis      (figures, summary.json, report.md)
    silo-analysis predict Ds=3m Do=30cm d=4mm z0=10m               (the theory alone, no DEM)
    silo-analysis study orifice --status                           (the drivers that launch YADE)

From Python::

    from analysis.runs.io import load_run, find_runs      # a run folder -> Run (params: SiloParams)
    from analysis.measures import fits                    # run_plateau, steady_flow, orifice_density, fit_k
    from analysis.model.predict import PredictInputs, predict
    q = fits.run_plateau(load_run("results/runs/<run>"))  # Q +- SE [kg/s]

Limits (of the simulations and so of every fit here):

* monodisperse spheres only: one grain diameter and one material; no size distributions and no
  non-spherical grains;
* flat-bottomed cylinders with one central orifice, circular or square; no hoppers, no eccentric or
  multiple orifices, no rectangular silos;
* Hertz-Mindlin contacts with Coulomb friction, as in the paper; no cohesion, rolling resistance or
  interstitial fluid;
* ``predict`` is the paper's theory, validated on spheres with mu >= 0.4, Ds = 24-30 d, Do = 6-10 d:
  outside that range it warns.
"""
