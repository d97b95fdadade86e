"""Studies as data: what each study varies, its tables, its fits and its figures.

A study is a table of runs (one per size: ``mini``, ``pilot``, ``full``; the files in
``yade_scripts/studies/``) and one entry of ``STUDIES`` saying which parameter fields it
varies, which across-run fits ``analysis.report.report`` makes of a series and which figures
``analysis.cli`` draws (``Fit`` and ``Figure`` entries, naming their functions as ``"module:function"``).  A *series* is a group of runs that agree on every field of
``PHYSICS_FIELDS`` except the varied ones, share one flow mode (steady flow at constant head, or
free discharges) and have at least two distinct values of the varied fields.  The study driver (``python -m analysis.drivers.study NAME``), the
report and the CLI iterate this registry; nothing else knows the studies by name.

The entries are here; each study is a module of this package holding its fits, their markdown and its
figures: ``orifice``, ``friction``, ``head``, ``surcharge``; ``common`` holds what they share, ``base`` the ``Study``
entry itself.  An entry's functions are resolved on their first call (``base.StudyFunction``): importing
the registry imports no study module, so no numpy, scipy or pandas.
"""
from __future__ import annotations

from analysis.studies.base import PHYSICS_FIELDS, SIZES, TABLE_DIR, Figure, Fit, Study, StudyFunction, series_key

__all__ = ["PHYSICS_FIELDS", "SIZES", "STUDIES", "TABLE_DIR", "Figure", "Fit", "Study", "StudyFunction", "get",
           "series_key"]

STUDIES = (
    Study(name="orifice", title="Orifice series", varies=("orifice_diameter",),
          tables=(("mini", "orifice-mini.table"), ("pilot", "orifice-pilot.table"), ("full", "orifice.table"),
                  ("fast", "orifice-fast.table")),
          fits=(Fit("orifice_rows", "orifice:_fit_orifice_rows", "orifice:_render_orifice_rows", per_row=True),
                Fit("k_with_C_fixed", "orifice:_fit_k", "orifice:_render_k"),
                Fit("C_and_k_free", "orifice:_fit_C_k", "orifice:_render_C_k"),
                Fit("tan_delta", "orifice:_fit_tan_delta", "orifice:_render_tan_delta"),
                Fit("dissipation", "orifice:_fit_dissipation", "orifice:_render_dissipation"),
                Fit("pressures_at_head", "steady_pressures:fit", "steady_pressures:render", per_row=True),
                Fit("fills_at_size", "fills:fit", "fills:render", per_row=True)),
          figures=(Figure("fig6_beverloo", "orifice:_fig_beverloo"),
                   Figure("fig_orifice_profiles", "orifice:_fig_orifice_profiles"),
                   Figure("fig4_pressures_steady", "steady_pressures:figure")),
          where=(("orifice_shape", "circle"),), overview=True, replicate_fills=True, compare="fills:compare"),
    Study(name="friction", title="Friction series", varies=("friction_grain", "friction_wall"),
          tables=(("pilot", "friction-pilot.table"), ("full", "friction.table")),
          fits=(Fit("mu_I_per_rule", "friction:_fit_mu_I", "friction:_render_mu_I"),),
          figures=(Figure("fig8_friction", "friction:_fig_friction"),),
          together=True),
    Study(name="head", title="Steady flow against the head", varies=("fill_height",),
          tables=(("mini", "head-ds10.table"), ("pilot", "head.table"), ("full", "head-friction.table")),
          fits=(Fit("q_of_head", "head:_fit_q_of_head", "head:_render_q_of_head"),
                Fit("tall_column", "tall_column:fit", "tall_column:render"),
                Fit("mu_I_of_heads", "mu_of_heads:fit", "mu_of_heads:render")),
          figures=(Figure("fig_q_of_head", "head:_fig_q_of_head"),
                   Figure("fig3_energy_budget_tall", "tall_column:figure")),
          where=(("feed", True),), main_by="runs"),
    Study(name="surcharge", title="A discharge forced by a surcharge", varies=("surcharge_pressure",),
          tables=(("pilot", "surcharge.table"),),
          fits=(Fit("surcharge", "surcharge:fit", "surcharge:render"),),
          figures=(Figure("fig_surcharge_flow", "surcharge:figure_flow"),
                   Figure("fig_surcharge_master", "surcharge:figure_master")),
          where=(("feed", False),), reads_flagged="surcharge:reads_flagged",
          compare="surcharge:compare_series", every_run="surcharge:jams"),
)


def get(name: str) -> Study:
    for s in STUDIES:
        if s.name == name:
            return s
    raise KeyError(f"no study {name!r}; studies: {[s.name for s in STUDIES]}")
