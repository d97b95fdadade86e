"""The paper's numbers beside ours: one table at the top of report.md, read from summary.json's series.

Each line names where our number comes from (which series, which fit) and how far it is from the paper's
in combined errors where both have errors.  The paper's silo (Ds = 30 mm) in the paper's material is the
orifice study's main series; a series of that silo in other grains (the ``fast`` preset's softer ones)
stands beside it, never for it; its independent fills give the packing term measured at that size
(``analysis.studies.fills``).  Lines whose series are missing are left out.
"""
from __future__ import annotations

import math

from analysis.model import theory
from analysis.studies import common
from analysis.studies.base import series_key
from yade_scripts.contract.params import SiloParams

PAPER = theory.PAPER
_PAPER_Y = SiloParams().young_modulus


def _study(name):
    from analysis import studies
    return studies.get(name)


def _paper_silo(o) -> bool:
    return bool(o) and abs((o.get("silo_diameter_m") or 0.0) - PAPER.silo_diameter) < 1e-9


def _series(across: dict):
    """(the orifice study's series of the paper's silo in the paper's grains, the same silo in other grains)."""
    key = series_key(_study("orifice"))
    every = [across.get(key)] + list(across.get(key + "_other") or [])
    paper = [o for o in every if _paper_silo(o) and o.get("young_modulus_Pa", _PAPER_Y) == _PAPER_Y]
    other = [o for o in every if _paper_silo(o) and o.get("young_modulus_Pa", _PAPER_Y) != _PAPER_Y]
    return (paper[0] if paper else None), (other[0] if other else None)


def _pm(x, e, fmt=".3f", scale=1.0) -> str:
    return f"{scale * x:{fmt}}" + ("" if e is None or not math.isfinite(e) else f" ± {scale * e:{fmt}}")


def _vs(x, e, ref, ref_e=0.0) -> str:
    d = x - ref
    err = math.hypot(e or 0.0, ref_e or 0.0)
    return f"{d / err:+.1f}" if err > 0 else "–"


def _soft(o) -> str:
    return f"Y = {o['young_modulus_Pa'] / 1e6:g} MPa"


def _k_lines(main, soft) -> list:
    out = []
    if main and main.get("k_with_C_fixed"):
        k = main["k_with_C_fixed"]
        out.append(("k (C = π√2/8)", f"{PAPER.k:g} ± {PAPER.k_stderr:g}", _pm(k["value"], k["stderr"]),
                    _vs(k["value"], k["stderr"], PAPER.k, PAPER.k_stderr),
                    f"paper's grains, {len(main['runs'])} rows on one fill, in-run errors only"))
        sh = (main.get("k_with_C_fixed_packing_term") or {}).get("shared")
        if sh:
            t = main["k_with_C_fixed_packing_term"]["packing_term"]
            out.append(("", "", _pm(sh["value"], sh["stderr"]), _vs(sh["value"], sh["stderr"], PAPER.k, PAPER.k_stderr),
                        f"the same rows with the small silo's packing term ({100 * t:.2g} %, one offset for the fill)"))
    out += _borrowed(main, "k_with_C_fixed", lambda b: (b["value"], b["stderr"], PAPER.k, PAPER.k_stderr, 1.0),
                     lambda b: f"{b['rows']} rows on one fill")
    f = (soft or {}).get("fills_at_size") or {}
    kf = f.get("k_with_C_fixed_measured_term")
    if kf:
        out.append(("k (C = π√2/8)" if not out else "", "" if out else f"{PAPER.k:g} ± {PAPER.k_stderr:g}",
                    _pm(kf["value"], kf["stderr"]), _vs(kf["value"], kf["stderr"], PAPER.k, PAPER.k_stderr),
                    f"{_soft(soft)}, {kf['rows']} rows on {kf['packings']} fills, the packing term measured over them "
                    f"({100 * f['term']['relative']:.2g} %)"))
    return out


def _borrowed(main, key, numbers, rows_text) -> list:
    """Lines of the main series with the packing term measured over the fills of its silo's other series
    (``fills.compare``): at the term's estimate and at the upper end of its 68 % interval."""
    p = (main or {}).get("packing_term_from_fills")
    out = []
    for at, which in (("at_estimate", "estimate"), ("at_upper", "upper end of its 68 % interval")):
        b = ((p or {}).get(at) or {}).get(key)
        if not b:
            continue
        x, e, ref, ref_e, scale = numbers(b)
        out.append(("", "", _pm(x, e, scale=scale), _vs(x, e, ref, ref_e),
                    f"paper's grains, {rows_text(b)}, with the packing term measured over the {p['fills']} fills of "
                    f"Y = {p['young_modulus_Pa'] / 1e6:g} MPa at this silo ({which}: {100 * p[at]['term']:.2g} %)"))
    return out


def _six(o):
    return [x for x in (o or {}).get("orifice_rows") or [] if abs(x["Do_m"] - 6e-3) < 1e-9]


def _q6_lines(main, soft) -> list:
    out = []
    paper = f"{1e3 * PAPER.Q_6mm_kg_per_s:.2f}"
    q6 = (main or {}).get("Q_at_6mm") or {}
    wt = q6.get("with_packing_term")
    if wt:
        out.append(("Q(Do = 6 mm) [g/s]", paper, _pm(wt["value"], wt["stderr"], scale=1e3),
                    _vs(wt["value"], wt["stderr"], PAPER.Q_6mm_kg_per_s),
                    f"paper's grains, {q6['rows']} row(s) on {wt['packings']} fill, with the small silo's packing term"
                    + (f"; Q/Q_Bev = {wt['beverloo_ratio']:.3f} ± {wt['beverloo_ratio'] * wt['stderr'] / wt['value']:.3f}"
                       if wt.get("beverloo_ratio") else "")))
    out += _borrowed(main, "Q_at_6mm", lambda b: (b["value"], b["stderr"], PAPER.Q_6mm_kg_per_s, 0.0, 1e3),
                     lambda b: f"{b['rows']} row(s) on one fill; Q/Q_Bev = {b['beverloo_ratio']:.3f} ± "
                               f"{b['beverloo_ratio_stderr']:.3f}")
    f = (soft or {}).get("fills_at_size") or {}
    six = [s for s in f.get("sizes") or [] if abs(s["Do_m"] - 6e-3) < 1e-9 and s.get("Q_with_term")]
    if six:
        s = six[0]
        q, r = s["Q_with_term"], s["ratio_with_term"]
        out.append(("" if out else "Q(Do = 6 mm) [g/s]", "" if out else paper, _pm(q["value"], q["stderr"], scale=1e3),
                    _vs(q["value"], q["stderr"], PAPER.Q_6mm_kg_per_s),
                    f"{_soft(soft)}, {s['fills']} fills, the packing term measured over them; Q/Q_Bev = "
                    f"{r['value']:.3f} ± {r['stderr']:.3f} ({r['z_from_1']:+.1f} errors from Beverloo's k = {PAPER.k:g})"))
    return out


def _density_lines(main, soft) -> list:
    out = []
    six = _six(main)
    if six:
        area = [x["rho_ratio"] for x in six if x.get("rho_ratio") is not None]
        grain = [x["rho_ratio_grain_mean"] for x in six if x.get("rho_ratio_grain_mean") is not None]
        if area:
            out.append(("ρo/ρb at Do = 6 mm", f"{PAPER.rho_ratio:g}", common.span(area, sep="–"), "–",
                        "paper's grains; v_o the area mean of the profile" + (
                            f" (the grain mean: {common.span(grain, sep='–')})" if grain else "")))
    for o, what in ((main, "paper's grains"), (soft, _soft(soft) if soft else "")):
        rb = [x["bulk_density_kg_per_m3"] for x in (o or {}).get("orifice_rows") or [] if x.get("bulk_density_kg_per_m3")]
        if rb:
            out.append(("ρb [kg/m³]" if not any(r[0].startswith("ρb") for r in out) else "",
                        f"{PAPER.bulk_density:g}" if not any(r[0].startswith("ρb") for r in out) else "",
                        common.span(rb, ".0f", "–"), "–",
                        f"{what}, {len({x['packing_key'] for x in o['orifice_rows']})} fill(s)"))
    return out


def _pressure_lines(main) -> list:
    rows = (main or {}).get("pressures_at_head") or []
    out = []
    for key, label in (("wall_sigma_rr_mean_Pa", "⟨σrr⟩ ÷ Walters (eq-walters2)"),
                       ("base_force_per_silo_area_Pa", "base F/As ÷ Walters (eq-szzo)"),
                       ("bottom_sigma_zz_grains_Pa", "σzz of the grains over the bottom Rs ÷ eq-szzo")):
        v = [r["at_head"][key]["ratio"] for r in rows if (r.get("at_head") or {}).get(key, {}).get("ratio") is not None]
        if v:
            out.append((label, "≈ 1 (tanδ = 0.204 fitted to both)", common.span(v, sep="–"), "–",
                        f"paper's grains, Ds = 30 mm, steady rows at H ≈ 1 Ds, tanδ = {PAPER.tan_delta:g}, {len(v)} rows"))
    return out


def _mu_I_lines(across) -> list:
    f = across.get(series_key(_study("friction")))
    if not f or not f.get("best_rule") or not f.get("rows"):
        return []
    rule = f["rules"].get(f["best_rule"]) or {}
    per = rule.get("per_run") or {}
    out = []
    for run, row in sorted(f["rows"].items(), key=lambda kv: kv[1]["mu"]):
        m = per.get(run) or {}
        if m.get("mu_I") is None:
            continue
        paper = f"{PAPER.mu_I:g}" if row["mu"] > 0.4 else "below 0.2 (Fig. 8b, no number in the text)"
        mark = "" if m.get("is_fit", True) and not m.get("at_bound") else " (at its bound: not a fit)"
        diff = f" ({100 * (m['mu_I'] / PAPER.mu_I - 1):+.0f} %)" if row["mu"] > 0.4 else ""
        # no z: the error is Q's alone and the two are not measured the same way (one head against a discharge)
        out.append((f"μ(I) at μ = {row['mu']:g}", paper, _pm(m["mu_I"], m.get("mu_I_stderr")) + diff + mark, "–",
                    f"Ds = {1e3 * f['silo_diameter_m']:g} mm, one steady head per row (H ≈ 1.5 Ds), rule "
                    f"{f['best_rule']}; the paper fits a whole discharge"))
    return out


def _mu_I_over_heads_lines(across) -> list:
    """mu(I) fitted over the heads of each head series (``studies.mu_of_heads``), under the friction series' best
    rule (``fixed`` without one)."""
    f = across.get(series_key(_study("friction"))) or {}
    rule = f.get("best_rule") or "fixed"
    key = series_key(_study("head"))
    out = []
    for res in [across.get(key)] + list(across.get(key + "_other") or []):
        m = (res or {}).get("mu_I_of_heads")
        e = ((m or {}).get("rules") or {}).get(rule) or {}
        fit = e.get("over_heads")
        if not fit:
            continue
        mark = "" if fit.get("is_fit", True) else " (at its bound: not a fit)"
        heads = common.span(m["heads_over_Ds"], ".2f", "–")
        out.append((f"μ(I) at μ = {m['mu']:g}, over heads", f"{PAPER.mu_I:g}" if m["mu"] > 0.4 else "below 0.2",
                    _pm(fit["value"], fit["stderr"], ".4f") + mark, "–",
                    f"Ds = {1e3 * res['silo_diameter_m']:g} mm, Do = {1e3 * m['orifice_diameter_m']:g} mm, steady Q at "
                    f"H/Ds = {heads} fitted together, rule {rule}; χ²/dof = {fit['chi2']:.1f}/{fit['dof']}"))
    return out


def _energy_lines(across) -> list:
    h = across.get(series_key(_study("head"))) or {}
    t = h.get("tall_column") or {}
    ten = [c for c in t.get("curve") or [] if abs(c["z0_over_Ds"] - 10.0) < 1e-9]
    if not ten:
        return []
    return [("W_out/W_g of a column of 10 Ds (Fig. 3)", "≪ 1", f"{ten[0]['W_out_over_W_g']:.3f}", "–",
             f"composed from the per-kilogram terms of the steady rows at Ds = {1e3 * h['silo_diameter_m']:g} mm "
             f"({len(t.get('rows') or [])} heads)")]


def lines(summary: dict) -> list:
    """## The paper's numbers beside ours (empty when no series holds any of them)."""
    across = summary.get("across_runs") or {}
    main, soft = _series(across)
    rows = (_k_lines(main, soft) + _q6_lines(main, soft) + _density_lines(main, soft) + _pressure_lines(main)
            + _mu_I_lines(across) + _mu_I_over_heads_lines(across) + _energy_lines(across))
    if not rows:
        return []
    out = ["## The paper's numbers beside ours", "",
           "Ours ± one standard error; \"z\": (ours − paper) in combined errors where both have errors, in ours "
           "where only ours has one. Each line's source is its series' section below.", "",
           "| quantity | paper | ours | z | ours from |", "|---|---|---|---|---|"]
    out += [f"| {q} | {p} | {o} | {z} | {how} |" for q, p, o, z, how in rows]
    return out + [""]
