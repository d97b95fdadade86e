"""The paper's numbers beside ours (``analysis.report.paper_table``): which series each line reads, and its z."""
from analysis.report import paper_table, report
from analysis.model import theory

PAPER = theory.PAPER


def _orifice(y=70e6, q6=3.2e-3, fills=None):
    o = {"silo_diameter_m": 0.03, "young_modulus_Pa": y, "steady_flow": True, "runs": ["a", "b"],
         "k_with_C_fixed": {"value": 1.70, "stderr": 0.01},
         "Q_at_6mm": {"rows": 1, "with_packing_term": {"value": q6, "stderr": 0.05e-3, "packings": 1,
                                                       "beverloo_ratio": 1.04}},
         "orifice_rows": [{"Do_m": 6e-3, "rho_ratio": 0.57, "rho_ratio_grain_mean": 0.53,
                           "bulk_density_kg_per_m3": 1472.0, "packing_key": "p1"}]}
    if fills:
        o["fills_at_size"] = fills
    return o


def test_the_paper_silo_in_the_papers_grains_is_read_and_the_soft_series_stands_beside_it():
    fills = {"term": {"relative": 0.02}, "k_with_C_fixed_measured_term": {"value": 1.66, "stderr": 0.04, "rows": 6,
                                                                          "packings": 3},
             "sizes": [{"Do_m": 6e-3, "fills": 3, "Q_with_term": {"value": 3.25e-3, "stderr": 0.06e-3},
                        "ratio_with_term": {"value": 1.05, "stderr": 0.02, "z_from_1": 2.5}}]}
    across = {"orifice_series": _orifice(),
              "orifice_series_other": [dict(_orifice(), silo_diameter_m=0.015),
                                       _orifice(y=7e6, q6=9.9e-3, fills=fills)]}
    text = "\n".join(paper_table.lines({"across_runs": across}))
    assert "| k (C = π√2/8) | 1.72 ± 0.02 | 1.700 ± 0.010 | -0.9 |" in text        # (1.70 - 1.72) / hypot(0.01, 0.02)
    assert "| 3.250 ± 0.060 | +2.2 | Y = 7 MPa, 3 fills" in text                     # (3.25 - 3.12) / 0.06
    assert "| 3.200 ± 0.050 | +1.6 | paper's grains" in text
    assert "9.900" not in text                      # the soft series' own Q_at_6mm never stands for the paper's
    assert "1.660 ± 0.040" in text and "measured over them (2 %)" in text


def test_without_a_paper_size_series_there_is_no_table_and_the_report_still_renders():
    assert paper_table.lines({"across_runs": {"orifice_series": dict(_orifice(), silo_diameter_m=0.015)}}) == []
    text = report.markdown({"runs": {}, "across_runs": {}, "refused_runs": {}}, [])
    assert "The paper's numbers beside ours" not in text


def test_mu_I_lines_compare_only_above_mu_0_4_and_say_a_bound_is_not_a_fit():
    f = {"silo_diameter_m": 0.024, "best_rule": "fixed",
         "rows": {"r1": {"mu": 0.1}, "r5": {"mu": 0.5}},
         "rules": {"fixed": {"per_run": {"r1": {"mu_I": 0.12, "mu_I_stderr": 0.001, "is_fit": True},
                                         "r5": {"mu_I": 0.18, "mu_I_stderr": 0.001, "is_fit": False,
                                                "at_bound": "upper"}}}}}
    text = "\n".join(paper_table.lines({"across_runs": {"friction_series": f}}))
    assert "| μ(I) at μ = 0.1 | below 0.2" in text
    assert "| μ(I) at μ = 0.5 | 0.2 | 0.180 ± 0.001 (-10 %) (at its bound: not a fit) | – |" in text


def test_the_papers_grains_with_the_term_the_soft_fills_measured_get_their_own_lines():
    borrowed = {"fills": 3, "young_modulus_Pa": 7e6, "term": {"relative": 0.004, "interval_68": [0.0, 0.02]},
                "at_estimate": {"term": 0.004, "k_with_C_fixed": {"value": 1.69, "stderr": 0.02, "rows": 6},
                                "Q_at_6mm": {"value": 3.2e-3, "stderr": 0.04e-3, "rows": 2, "beverloo_ratio": 1.05,
                                             "beverloo_ratio_stderr": 0.013}},
                "at_upper": {"term": 0.02, "k_with_C_fixed": {"value": 1.65, "stderr": 0.04, "rows": 6},
                             "Q_at_6mm": {"value": 3.2e-3, "stderr": 0.08e-3, "rows": 2, "beverloo_ratio": 1.05,
                                          "beverloo_ratio_stderr": 0.026}}}
    across = {"orifice_series": dict(_orifice(), packing_term_from_fills=borrowed)}
    text = "\n".join(paper_table.lines({"across_runs": across}))
    assert "| 1.690 ± 0.020 | -1.1 | paper's grains, 6 rows on one fill, with the packing term measured over the 3 " \
           "fills of Y = 7 MPa at this silo (estimate: 0.4 %)" in text              # (1.69 - 1.72) / hypot(0.02, 0.02)
    assert "| 3.200 ± 0.080 | +1.0 |" in text and "(upper end of its 68 % interval: 2 %)" in text   # 0.08 / 0.08
