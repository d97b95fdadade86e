"""The packing term measured over the independent fills of a series (``analysis.studies.fills``)."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from analysis.measures import errors
from analysis.model import theory
from analysis.studies import fills

D = 1e-3


def _series(factors, rel_err=0.005, sizes=(6e-3, 10e-3), rho_b=1470.0):
    """Rows of Beverloo's Q (k = 1.72) on fills whose Q is off by ``factors`` (one per fill, every size)."""
    runs, per_run = [], {}
    for i, f in enumerate(factors):
        for do in sizes:
            q_bev = float(theory.beverloo_array(np.array([do]), D, rho_b, theory.C_CIRCLE, 1.72)[0])
            name = f"Do{do * 1e3:g}_fill{i + 1}"
            runs.append(SimpleNamespace(name=name, params=SimpleNamespace(orifice_diameter=do, grain_diameter=D)))
            per_run[name] = {"orifice_diameter_m": do, "Q_kg_per_s": f * q_bev, "Q_stderr_kg_per_s": rel_err * f * q_bev,
                             "Q_over_Q_beverloo": f, "bulk_density_kg_per_m3": rho_b, "packing_key": f"fill{i + 1}"}
    return runs, per_run


def test_a_series_of_one_packing_has_nothing_to_say():
    runs, per_run = _series([1.0])
    assert fills.fit(runs, per_run) == {}
    assert fills.render({}) == []


def test_fills_that_agree_within_their_errors_measure_no_term_and_k_stays():
    runs, per_run = _series([1.0, 1.002, 0.998])
    o = fills.fit(runs, per_run)["fills_at_size"]
    assert [s["fills"] for s in o["sizes"]] == [3, 3]
    assert o["term"]["relative"] < 0.004 and o["term"]["interval_68"][0] == 0.0
    assert o["small_silo_term_inside"] is (o["term"]["interval_68"][1] >= errors.PACKING_TERM.relative)
    k = o["k_with_C_fixed_measured_term"]
    assert k["value"] == pytest.approx(1.72, abs=0.02) and k["packings"] == 3 and k["rows"] == 6
    six = o["sizes"][0]["ratio_with_term"]
    assert six["value"] == pytest.approx(1.0, abs=0.005)


def test_fills_that_spread_beyond_their_errors_give_the_term_and_widen_q_over_beverloo():
    runs, per_run = _series([1.0, 1.06, 0.95, 1.03], rel_err=0.004)
    o = fills.fit(runs, per_run)["fills_at_size"]
    sd = np.std([1.0, 1.06, 0.95, 1.03], ddof=1)
    assert o["term"]["relative"] == pytest.approx(sd, rel=0.3)
    assert not o["small_silo_term_inside"]
    assert o["sizes"][0]["p_in_run_errors"] < 1e-6
    # the mean over fills carries the term: its error is about sd / sqrt(fills), far above the in-run errors'
    assert o["sizes"][0]["ratio_with_term"]["stderr"] > 0.5 * sd / 2
    text = "\n".join(fills.render({"fills_at_size": o}))
    assert "**outside** that interval" in text and "from 8 rows on 4 fills over 2 orifice size(s)" in text


def test_replicates_on_one_packing_count_as_one_fill():
    runs, per_run = _series([1.0, 1.01])
    per_run["Do6_fill2"]["packing_key"] = "fill1"       # the second 6-mm row is a replicate on fill 1
    o = fills.fit(runs, per_run)["fills_at_size"]
    assert [1e3 * s["Do_m"] for s in o["sizes"]] == [10.0]      # only 10 mm has two fills
    assert "term_error" in o and "degrees of freedom" in o["term_error"]
    assert "no packing term from these fills" in "\n".join(fills.render({"fills_at_size": o}))


def _main_series(factor6=1.05, rel_err=0.01, rho_b=1470.0):
    """A main series' result dict: Do = 6-10 mm on one packing, Beverloo's Q (k = 1.72) but ``factor6`` at 6 mm."""
    rows = []
    for do in (6e-3, 7e-3, 8e-3, 9e-3, 10e-3):
        f = factor6 if do == 6e-3 else 1.0
        q = f * float(theory.beverloo_array(np.array([do]), D, rho_b, theory.C_CIRCLE, 1.72)[0])
        rows.append({"Do_m": do, "Q_kg_per_s": q, "Q_stderr_kg_per_s": rel_err * q, "Q_over_Q_beverloo": f,
                     "bulk_density_kg_per_m3": rho_b, "packing_key": "one"})
    return {"silo_diameter_m": 0.03, "grain_diameter_m": D, "steady_flow": True, "orifice_rows": rows}


def _fills_series(factors, rel_err=0.01):
    runs, per_run = _series(factors, rel_err=rel_err, sizes=(6e-3,))
    o = fills.fit(runs, per_run)
    return dict(o, silo_diameter_m=0.03, steady_flow=True, young_modulus_Pa=7e6, runs=[r.name for r in runs])


def test_a_series_on_one_packing_borrows_the_term_of_a_series_of_the_same_silo_that_measured_it():
    main = _main_series()
    soft = _fills_series([1.05, 1.12, 0.99, 1.03])         # fills spread far beyond their 1 % errors
    t = soft["fills_at_size"]["term"]
    assert "k_with_C_fixed_measured_term" not in soft["fills_at_size"]      # one orifice: no k over fills
    p = fills.compare(main, [soft])["packing_term_from_fills"]
    assert p["term"] == t and p["fills"] == 4
    est, up = p["at_estimate"], p["at_upper"]
    assert est["term"] == t["relative"] and up["term"] == t["interval_68"][1] > t["relative"]
    # one packing: the term is one offset shared by every row, so Q(6 mm)'s error holds it whole
    q = est["Q_at_6mm"]
    assert q["stderr"] == pytest.approx(q["value"] * math.hypot(0.01, t["relative"]), rel=1e-6)
    assert up["Q_at_6mm"]["stderr"] > q["stderr"] and up["k_with_C_fixed"]["stderr"] > est["k_with_C_fixed"]["stderr"]
    assert q["beverloo_ratio"] == pytest.approx(1.05)
    theirs = p["their_Q_at_6mm"]        # the verdict reads both series at the upper end of the term's interval
    assert theirs["ratio_at_upper"]["stderr"] > theirs["ratio_with_term"]["stderr"]
    text = "\n".join(fills.render(dict(main, **fills.compare(main, [soft]))))
    assert "over the 4 independent fills of its Y = 7 MPa series" in text
    assert "not shown to be more than the fill-to-fill spread" in text      # 5 % against a term of about 5 %


def test_an_excess_on_every_fill_beyond_the_spread_is_called_so_and_other_silos_lend_nothing():
    main = _main_series(factor6=1.05, rel_err=0.005)
    soft = _fills_series([1.052, 1.049, 1.055], rel_err=0.005)
    p = fills.compare(main, [soft])["packing_term_from_fills"]
    assert p["their_Q_at_6mm"]["ratio_with_term"]["z_from_1"] > 2 and p["at_estimate"]["Q_at_6mm"]["z_from_1"] > 2
    assert "above Beverloo beyond the fill-to-fill spread on both" in fills._verdict(p)
    assert fills.compare(main, [dict(soft, silo_diameter_m=0.024)]) == {}   # another silo's fills
    assert fills.compare(main, [dict(soft, steady_flow=False)]) == {}       # the other flow mode's
    assert fills.compare(dict(main, **soft), [soft]) == {}                   # the main series measured its own
