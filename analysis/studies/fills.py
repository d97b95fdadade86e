"""Independent fills of one silo: the packing term measured where a series has them.

Rows of one orifice size on different packings (``fill_seed``) differ by more than their in-run errors when
the packing matters; that excess is the packing term (``analysis.measures.errors``), which the report
otherwise takes from the small precision scene (``errors.PACKING_TERM``, 1.33 % of Q) and applies to every
silo as an assumption.  Where a series holds two or more fills at some orifice size, ``fit`` measures the
term at that size (one relative term over the sizes, each size a mean of its own, the rows of one fill sharing its offset
whatever their orifice: ``errors.estimate_packing_term_rows``), sets it beside the small silo's, and refits what depends on it with
the measured term: Beverloo's k with C fixed (the rows of one fill share the term) and Q/Q_Beverloo at each
size over its fills.  Replicate rows on one packing count as one fill (their weighted mean).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2 as chi2_dist

from analysis.measures import errors, fits
from analysis.model import theory
from analysis.studies import common

PAPER = theory.PAPER


def _per_fill(rows) -> list:
    """(packing, Q, Q error, Q/Q_Bev) per packing of rows of one orifice size; replicates on one packing: their
    weighted mean."""
    out = []
    for key in dict.fromkeys(r["packing"] for r in rows):
        mine = [r for r in rows if r["packing"] == key]
        w = np.array([1.0 / r["Q_err"] ** 2 for r in mine])
        q = float(np.sum(w * [r["Q"] for r in mine]) / np.sum(w))
        ratio = float(np.sum(w * [r["ratio"] for r in mine]) / np.sum(w))
        out.append({"packing": key, "Q": q, "Q_err": float(1.0 / math.sqrt(np.sum(w))), "ratio": ratio,
                    "runs": [r["run"] for r in mine]})
    return out


def fit(group, per_run) -> dict:
    """The packing term measured over the fills of a series, and what it changes; {} when no orifice size of the
    series has two fills."""
    rows = []
    for r in group:
        s = per_run[r.name]
        if not (s.get("Q_kg_per_s") and (s.get("Q_stderr_kg_per_s") or 0) > 0 and s.get("Q_over_Q_beverloo")):
            continue
        rows.append({"run": r.name, "Do": r.params.orifice_diameter, "Q": s["Q_kg_per_s"],
                     "Q_err": s["Q_stderr_kg_per_s"], "ratio": s["Q_over_Q_beverloo"],
                     "rho_b": s["bulk_density_kg_per_m3"], "packing": s.get("packing_key") or r.name})
    sizes = {}
    for do in sorted({x["Do"] for x in rows}):
        fills = _per_fill([x for x in rows if x["Do"] == do])
        if len(fills) >= 2:
            sizes[do] = fills
    if not sizes:
        return {}
    out = {"sizes": [_size_entry(do, fills) for do, fills in sizes.items()],
           "small_silo_term": errors.PACKING_TERM.as_dict()}
    every = [(do, f) for do, fills in sizes.items() for f in fills]
    try:
        term = errors.estimate_packing_term_rows(
            [f["Q"] for _, f in every], [f["Q_err"] for _, f in every], [do for do, _ in every],
            [f["packing"] for _, f in every],
            source=f"REML over the fills of {len(sizes)} orifice size(s) of this series, one offset per fill")
    except ValueError as exc:
        return {"fills_at_size": dict(out, term_error=str(exc))}
    out["term"] = term.as_dict()
    out["small_silo_term_inside"] = bool(term.lower <= errors.PACKING_TERM.relative <= term.upper)  # upper: inf if unbounded
    out["fills"] = len({f["packing"] for _, f in every})
    for entry, fills in zip(out["sizes"], sizes.values()):
        entry["ratio_with_term"] = _ratio_over_fills(entry, term.relative)
        m, e, _ = errors.mean_over_packings(entry["Q_kg_per_s"], entry["Q_stderr_kg_per_s"], entry["packings"],
                                            term.relative)
        entry["Q_with_term"] = {"value": m, "stderr": e}
    if len({x["Do"] for x in rows}) >= 2:
        out["k_with_C_fixed_measured_term"] = _k_with_term(group, per_run, term.relative)
    return {"fills_at_size": out}


def _ratio_over_fills(entry: dict, term: float) -> dict:
    """Q/Q_Beverloo over the fills of one size (``_size_entry``) with the packing term ``term``, and its z from 1."""
    r = np.array(entry["Q_over_Q_beverloo"])
    se = r * np.array(entry["Q_stderr_kg_per_s"]) / np.array(entry["Q_kg_per_s"])
    m, e, _ = errors.mean_over_packings(r, se, entry["packings"], term)
    return {"value": m, "stderr": e, "z_from_1": (m - 1.0) / e}


def _size_entry(do: float, fills: list) -> dict:
    q = np.array([f["Q"] for f in fills])
    se = np.array([f["Q_err"] for f in fills])
    w = 1.0 / se ** 2
    mean = float(np.sum(w * q) / np.sum(w))
    chi2 = float(np.sum(w * (q - mean) ** 2))
    return {"Do_m": do, "fills": len(fills), "packings": [f["packing"] for f in fills], "Q_kg_per_s": q.tolist(),
            "Q_over_Q_beverloo": [f["ratio"] for f in fills],
            "Q_stderr_kg_per_s": se.tolist(), "runs": [f["runs"] for f in fills],
            "relative_sd": float(np.std(q, ddof=1) / np.mean(q)), "median_relative_stderr": float(np.median(se / q)),
            "chi2_in_run_errors": chi2, "dof": len(fills) - 1,
            "p_in_run_errors": float(chi2_dist.sf(chi2, len(fills) - 1))}


def _k_with_term(group, per_run, term: float):
    """Beverloo's k with C fixed over every row of the series, the measured term shared by the rows of one fill
    (``orifice._with_packing_term``); None where the fit cannot be made."""
    from analysis.studies import orifice
    return _k_on_table(orifice.orifice_table(group, per_run), term)


def _k_on_table(tab, term: float):
    """k with C fixed over the rows of ``tab`` (``orifice.orifice_table``'s columns), the rows of one packing sharing
    ``term`` (``orifice._with_packing_term``); None where the fit cannot be made."""
    from analysis.studies import orifice
    d = float(tab["d"].iloc[0])
    try:
        k0 = fits.fit_k(tab["Do"], tab["Q"], tab["Q_err"], tab["rho_b"], d)
    except (ValueError, RuntimeError):
        return None
    res = orifice._with_packing_term(tab, fits.fit_k, theory.beverloo_array(tab["Do"], d, tab["rho_b"], PAPER.C, k0.value),
                                     term=term, bounds=(("shared", True),))
    if not res.get("shared"):
        return None
    return dict(res["shared"], term=term, packings=res["packings"], rows=len(tab))


def render(o) -> list:
    f = o.get("fills_at_size")
    if not f:
        return render_borrowed(o)
    small = f["small_silo_term"]
    lines = ["", "Independent fills of this silo (rows of one orifice size on different packings; replicates on one "
             "packing as their weighted mean): their spread against their in-run errors measures the packing term at "
             f"this size, beside the {100 * small['relative']:.2g} % (68 %: {100 * small['interval_68'][0]:.2g}–"
             f"{100 * small['interval_68'][1]:.2g} %) the report takes from the small precision scene.", "",
             "| Do [mm] | fills | Q per fill [g/s] | sd over fills | median in-run error | χ² (in-run errors only) | "
             "Q/Q_Bev over fills, with the measured term |",
             "|---|---|---|---|---|---|---|"]
    for s in f["sizes"]:
        per = ", ".join(f"{1e3 * q:.3f} ± {1e3 * e:.3f}" for q, e in zip(s["Q_kg_per_s"], s["Q_stderr_kg_per_s"]))
        rt = s.get("ratio_with_term")
        lines.append(f"| {1e3 * s['Do_m']:g} | {s['fills']} | {per} | {100 * s['relative_sd']:.2f} % | "
                     f"{100 * s['median_relative_stderr']:.2f} % | {s['chi2_in_run_errors']:.1f} / {s['dof']} "
                     f"(p = {s['p_in_run_errors']:.2g}) | "
                     + (f"{rt['value']:.3f} ± {rt['stderr']:.3f} ({rt['z_from_1']:+.1f} errors from 1)" if rt else "–")
                     + " |")
    lines.append("")
    if f.get("term_error"):
        return lines + [f"- no packing term from these fills: {f['term_error']}"]
    t = f["term"]
    hi = t["interval_68"][1]
    lines.append(f"- packing term at this size: **{100 * t['relative']:.2f} %** of Q (68 %: {100 * t['interval_68'][0]:.2f}–"
                 + (f"{100 * hi:.2f} %" if hi is not None else "unbounded by these fills") + f"), from {t['n']} rows on "
                 f"{len({p for s in f['sizes'] for p in s['packings']})} fills over {len(f['sizes'])} orifice size(s), "
                 "the rows of one fill sharing its offset; the "
                 f"small silo's {100 * small['relative']:.2g} % is "
                 + ("inside that interval" if f["small_silo_term_inside"] else "**outside** that interval"))
    k = f.get("k_with_C_fixed_measured_term")
    if k:
        lines.append(f"- k with C = π√2/8 fixed, the measured term shared by the rows of one fill: {k['value']:.3f} ± "
                     f"{k['stderr']:.3f} ({common.against(k['value'], k['stderr'], PAPER.k, PAPER.k_stderr)}), "
                     f"{k['rows']} rows on {k['packings']} packings" + common.goodness_text(k))
    return lines


def _table_of_rows(o: dict):
    """The main series' rows (``orifice_rows``) with a Q error, in ``orifice.orifice_table``'s columns."""
    import pandas as pd
    rows = [x for x in o.get("orifice_rows") or [] if x.get("Q_stderr_kg_per_s")]
    return pd.DataFrame({"Do": [x["Do_m"] for x in rows], "Q": [x["Q_kg_per_s"] for x in rows],
                         "Q_err": [x["Q_stderr_kg_per_s"] for x in rows],
                         "rho_b": [x["bulk_density_kg_per_m3"] for x in rows],
                         "d": [o["grain_diameter_m"]] * len(rows), "packing": [x["packing_key"] for x in rows]})


def _borrowed(o: dict, term: float) -> dict:
    """The main series ``o`` with ``term``: k with C fixed (the rows of one fill share it) and Q, Q/Q_Bev at
    Do = 6 mm (``orifice._q_at_6mm_with_packing_term``)."""
    from analysis.studies import orifice
    out = {"term": term}
    tab = _table_of_rows(o)
    if tab["Do"].nunique() >= 2:
        k = _k_on_table(tab, term)
        if k:
            out["k_with_C_fixed"] = k
    six = [x for x in o.get("orifice_rows") or [] if abs(x["Do_m"] - 6e-3) < 1e-9 and x.get("Q_stderr_kg_per_s")
           and x.get("Q_over_Q_beverloo")]
    if six:
        q = orifice._q_at_6mm_with_packing_term(six, [x["Q_kg_per_s"] for x in six],
                                                [x["Q_stderr_kg_per_s"] for x in six], term=term)
        ratio_err = q["beverloo_ratio"] * q["stderr"] / q["value"]
        out["Q_at_6mm"] = dict(q, rows=len(six), beverloo_ratio_stderr=ratio_err,
                               z_from_1=(q["beverloo_ratio"] - 1.0) / ratio_err)
    return out


def compare(main: dict, others: list) -> dict:
    """The packing term of another series of the same silo and flow mode, measured over its fills, applied to the
    main series where that one measures none (its rows on one packing): ``{"packing_term_from_fills": ...}`` with
    k and Q(6 mm) at the term's estimate and at the upper end of its 68 % interval; {} where no series measured it."""
    if (main.get("fills_at_size") or {}).get("term") or not main.get("orifice_rows") or not main.get("grain_diameter_m"):
        return {}
    src = [o for o in others if (o.get("fills_at_size") or {}).get("term")
           and abs((o.get("silo_diameter_m") or 0) - (main.get("silo_diameter_m") or -1)) < 1e-9
           and o.get("steady_flow") == main.get("steady_flow")]
    if not src:
        return {}
    o = max(src, key=lambda x: x["fills_at_size"]["fills"])
    f = o["fills_at_size"]
    t = f["term"]
    if not any(x.get("Q_stderr_kg_per_s") for x in main["orifice_rows"]):
        return {}
    out = {"term": t, "young_modulus_Pa": o.get("young_modulus_Pa"), "fills": f["fills"],
           "runs": o.get("runs"), "at_estimate": _borrowed(main, t["relative"])}
    upper = t["interval_68"][1]
    if upper is not None:
        out["at_upper"] = _borrowed(main, upper)
    six = [s for s in f["sizes"] if abs(s["Do_m"] - 6e-3) < 1e-9 and s.get("ratio_with_term")]
    if six:
        s = six[0]
        out["their_Q_at_6mm"] = {"fills": s["fills"], "Q_with_term": s["Q_with_term"],
                                 "ratio_with_term": s["ratio_with_term"], "ratio_per_fill": s.get("Q_over_Q_beverloo")}
        if upper is not None:       # their mean at the upper end as well
            out["their_Q_at_6mm"]["ratio_at_upper"] = _ratio_over_fills(s, upper)
    return {"packing_term_from_fills": out}


def _borrowed_lines(b: dict, what: str) -> list:
    lines = []
    k = b.get("k_with_C_fixed")
    if k:
        lines.append(f"  - {what}: k with C = π√2/8 fixed = {k['value']:.3f} ± {k['stderr']:.3f} "
                     f"({common.against(k['value'], k['stderr'], PAPER.k, PAPER.k_stderr)}), {k['rows']} rows on "
                     f"{k['packings']} packing(s) sharing it" + common.goodness_text(k))
    q = b.get("Q_at_6mm")
    if q:
        lines.append(f"  - {what}: Q(Do = 6 mm) = {1e3 * q['value']:.3f} ± {1e3 * q['stderr']:.3f} g/s "
                     f"({(q['value'] - PAPER.Q_6mm_kg_per_s) / q['stderr']:+.1f} of those errors from the paper's "
                     f"{1e3 * PAPER.Q_6mm_kg_per_s:.2f}); Q/Q_Bev = {q['beverloo_ratio']:.3f} ± "
                     f"{q['beverloo_ratio_stderr']:.3f} ({q['z_from_1']:+.1f} errors from Beverloo's k = {PAPER.k:g})")
    return lines


def _verdict(p: dict) -> str:
    """Whether Q(6 mm) stands above Beverloo beyond the fill-to-fill spread: on the main series at the upper end of
    the term's interval (the estimate where unbounded) and on the series whose fills measured it."""
    mine = (p.get("at_upper") or p["at_estimate"]).get("Q_at_6mm")
    theirs = p.get("their_Q_at_6mm") or {}
    theirs = theirs.get("ratio_at_upper") if p.get("at_upper") else theirs.get("ratio_with_term")
    if not mine or not theirs:
        return ""
    where = "the upper end of its 68 % interval" if p.get("at_upper") else "its estimate (the interval is unbounded)"
    both = min(mine["z_from_1"], theirs["z_from_1"])
    says = ("above Beverloo beyond the fill-to-fill spread on both" if both > 2.0 else
            "not beyond twice its error on at least one of them: not shown to be more than the fill-to-fill spread")
    return (f"- **the 6-mm excess over Beverloo** (k = {PAPER.k:g}), with the measured term at {where}: "
            f"{mine['beverloo_ratio']:.3f} ± {mine['beverloo_ratio_stderr']:.3f} in the paper's grains "
            f"({mine['z_from_1']:+.1f}), {theirs['value']:.3f} ± {theirs['stderr']:.3f} over the "
            f"{p['their_Q_at_6mm']['fills']} fills of Y = {p['young_modulus_Pa'] / 1e6:g} MPa ({theirs['z_from_1']:+.1f}): "
            + says)


def render_borrowed(o) -> list:
    p = o.get("packing_term_from_fills")
    if not p:
        return []
    t = p["term"]
    hi = t["interval_68"][1]
    lines = ["", f"With the packing term measured at this silo over the {p['fills']} independent fills of its "
             f"Y = {p['young_modulus_Pa'] / 1e6:g} MPa series ({100 * t['relative']:.2f} % of Q, 68 %: "
             f"{100 * t['interval_68'][0]:.2f}–" + (f"{100 * hi:.2f} %" if hi is not None else "unbounded")
             + "; a relative term, applied here to the paper's grains, whose rows stand on one packing and share it):"]
    lines += _borrowed_lines(p["at_estimate"], f"at the estimate ({100 * t['relative']:.2f} %)")
    if p.get("at_upper"):
        lines += _borrowed_lines(p["at_upper"], f"at the upper end ({100 * hi:.2f} %)")
    v = _verdict(p)
    return lines + ([v] if v else [])
