"""The orifice study: Q against Do, one run per orifice (free discharges, or steady rows at one head).

Its fits (``FITS``): each row beside the paper's numbers (``orifice_rows``, shown whatever the
number of rows), Beverloo's k with C = pi sqrt2/8 and C and k both free, each also with the packing
term in Q's errors and without the smallest orifice; over the free discharges, tan(delta) from the
pressures and mu(I), alpha from the dissipation against M.  Its figures: fig6_beverloo (Q against
(Do/d - k)^{5/2}, Q/Q_Beverloo for every orifice series) and fig_orifice_profiles (Appendix C).
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pandas as pd

from analysis import studies
from analysis.measures import errors, fits, steady
from analysis.model import theory
from analysis.runs.io import ENERGY_COLUMNS, PRESSURE_COLUMNS
from analysis.studies import common
from yade_scripts.contract.params import SiloParams

PAPER = theory.PAPER


# ------------------------------------------------------------------------------ study fits
def orifice_table(group, per_run: dict) -> pd.DataFrame:
    """Do, Q, its error, rho_b, d and the packing of the runs of an orifice series that have a Q."""
    rows = [(r, per_run[r.name]) for r in group if "Q_kg_per_s" in per_run[r.name]]
    return pd.DataFrame({"Do": [s["orifice_diameter_m"] for _, s in rows], "Q": [s["Q_kg_per_s"] for _, s in rows],
                         "Q_err": [s["Q_stderr_kg_per_s"] or np.nan for _, s in rows],
                         "rho_b": [s["bulk_density_kg_per_m3"] for _, s in rows],
                         "d": [r.params.grain_diameter for r, _ in rows],
                         # a row whose packing is not known counts as a packing of its own
                         "packing": [s.get("packing_key") or r.name for r, s in rows]})


def _with_packing_term(tab, fit, model_q, term: float | None = None, bounds=(("shared", True), ("independent", False))):
    """``fit`` (fits.fit_k or fits.fit_C_k) with the packing term (default ``errors.PACKING_TERM``) in the rows'
    errors: shared by the rows of one packing (a common offset) and, the other bound, independent per row
    (``bounds``: which of the two); a bound left out where its fit fails.

    The term's covariance is built on ``model_q`` (the fit's own Q at each row), not on the measured Q: a
    relative term scaled by the data pulls a generalised least-squares fit low (Peelle's puzzle).  The model
    is refitted once with the covariance from the first pass."""
    term = errors.PACKING_TERM.relative if term is None else term
    out = {"packing_term": term, "packings": int(tab["packing"].nunique())}
    if not np.all(np.isfinite(tab["Q_err"]) & (tab["Q_err"] > 0)):
        return dict(out, error="a row without a Q error: no fit with the packing term")
    args = (tab["rho_b"], float(tab["d"].iloc[0]))
    for how, shared in bounds:
        scale = np.asarray(model_q, float)
        try:
            for _ in range(2):
                cov = errors.covariance(scale, tab["Q_err"], tab["packing"], term, shared=shared)
                res = fit(tab["Do"], tab["Q"], cov, *args)
                C, k = (res[0].value, res[1].value) if isinstance(res, tuple) else (PAPER.C, res.value)
                scale = theory.beverloo_array(tab["Do"], args[1], tab["rho_b"], C, k)
        except (ValueError, RuntimeError, np.linalg.LinAlgError):
            continue
        out[how] = [r.as_dict() for r in res] if isinstance(res, tuple) else res.as_dict()
    return out


def _fit_without_smallest(tab, fit, min_sizes: int):
    """``fit`` (fits.fit_k or fits.fit_C_k) on the series less its smallest orifice, where (Do - k d) is
    least sure; None with fewer than ``min_sizes`` orifice sizes or where the fit fails."""
    if tab["Do"].nunique() < min_sizes:
        return None
    rest = tab[tab["Do"] > tab["Do"].min()]
    try:
        return fit(rest["Do"], rest["Q"], rest["Q_err"], rest["rho_b"], float(tab["d"].iloc[0]))
    except (ValueError, RuntimeError):
        return None


def _fit_k(group, per_run):
    tab = orifice_table(group, per_run)
    k = fits.fit_k(tab["Do"], tab["Q"], tab["Q_err"], tab["rho_b"], float(tab["d"].iloc[0]))
    out = {"k_with_C_fixed": dict(k.as_dict(), Do_m=[float(x) for x in tab["Do"]]), "C_fixed": PAPER.C}
    k2 = _fit_without_smallest(tab, fits.fit_k, 3)
    if k2 is not None:
        out["k_with_C_fixed_without_smallest"] = dict(k2.as_dict(), without_Do_m=float(tab["Do"].min()))
    out["k_with_C_fixed_packing_term"] = _with_packing_term(
        tab, fits.fit_k, theory.beverloo_array(tab["Do"], float(tab["d"].iloc[0]), tab["rho_b"], PAPER.C, k.value))
    return out


def _render_k(o):
    k = o["k_with_C_fixed"]
    lines = [f"- k with C = π√2/8 fixed: **{k['value']:.3f} ± {k['stderr']:.3f}** "
             f"(paper {PAPER.k:g} ± {PAPER.k_stderr:g}: {common.against(k['value'], k['stderr'], PAPER.k, PAPER.k_stderr)}), "
             f"from {len(o['runs'])} runs (refused runs excluded)" + common.goodness_text(k, k.get("Do_m"))]
    k2 = o.get("k_with_C_fixed_without_smallest")
    if k2:
        lines.append(f"- without Do = {1e3 * k2['without_Do_m']:g} mm (the smallest): k = {k2['value']:.3f} ± "
                     f"{k2['stderr']:.3f} ({common.against(k2['value'], k2['stderr'], PAPER.k, PAPER.k_stderr)})"
                     + common.goodness_text(k2))
    return lines + common.packing_term_lines(o.get("k_with_C_fixed_packing_term"), "k") + common.chi2_flag(k, "C-fixed k")


def _fit_C_k(group, per_run):
    tab = orifice_table(group, per_run)
    try:
        C, k2 = fits.fit_C_k(tab["Do"], tab["Q"], tab["Q_err"], tab["rho_b"], float(tab["d"].iloc[0]))
        out = {"C_free": C.as_dict(), "k_free": k2.as_dict()}
    except (ValueError, RuntimeError) as exc:
        return {"C_k_free_error": str(exc)}
    ck = _fit_without_smallest(tab, fits.fit_C_k, 4)
    if ck is not None:
        out.update(C_free_without_smallest=ck[0].as_dict(), k_free_without_smallest=ck[1].as_dict(),
                   free_without_Do_m=float(tab["Do"].min()))
    out["C_and_k_free_packing_term"] = _with_packing_term(
        tab, fits.fit_C_k, theory.beverloo_array(tab["Do"], float(tab["d"].iloc[0]), tab["rho_b"], C.value, k2.value))
    return out


def _render_C_k(o):
    if "C_free" not in o:
        return []
    lines = []
    for C, k, head in ((o["C_free"], o["k_free"], "C and k free"),
                       (o.get("C_free_without_smallest"), o.get("k_free_without_smallest"),
                        f"C and k free without Do = {1e3 * (o.get('free_without_Do_m') or 0):g} mm")):
        if C is None:
            continue
        lines.append(f"- {head}: C = {C['value']:.3f} ± {C['stderr']:.3f} (π√2/8 = {theory.C_CIRCLE:.3f}: "
                     f"{common.against(C['value'], C['stderr'], theory.C_CIRCLE)}), k = {k['value']:.2f} ± {k['stderr']:.2f} "
                     f"(paper {PAPER.k:g}: {common.against(k['value'], k['stderr'], PAPER.k, PAPER.k_stderr, '.2f')})"
                     + common.goodness_text(C))
    pt = o.get("C_and_k_free_packing_term") or {}
    for how in ("shared", "independent"):
        if pt.get(how):
            C, k = pt[how]
            lines.append(f"- C and k free with the packing term ({100 * pt['packing_term']:.2g} % of Q, {how}): "
                         f"C = {C['value']:.3f} ± {C['stderr']:.3f} ({common.against(C['value'], C['stderr'], theory.C_CIRCLE)}), "
                         f"k = {k['value']:.2f} ± {k['stderr']:.2f}" + common.goodness_text(C))
    return lines + common.chi2_flag(o["C_free"], "C-and-k")


def _fit_orifice_rows(group, per_run):
    """Each row of an orifice series beside the paper's numbers: Q with its error, Q/Q_Beverloo, rho_o/rho_b
    (steady rows: with its block error), rho_b and the packing fractions (bulk: M/(As h), core: 2 d from the
    walls, base and surface), and at Do = 6 mm Q against the paper's 3.12 g/s (``_q_at_6mm``).
    """
    rows = [_orifice_row(r, per_run[r.name]) for r in sorted(group, key=lambda r: r.params.orifice_diameter)
            if "Q_kg_per_s" in per_run[r.name]]
    paper_silo = group and all(abs(r.params.silo_diameter - PAPER.silo_diameter) < 1e-9
                               and abs(r.params.grain_diameter - 1e-3) < 1e-12 for r in group)
    six = [x for x in rows if abs(x["Do_m"] - 6e-3) < 1e-9] if paper_silo else []     # the paper's Q is at Ds = 30 mm
    return {"orifice_rows": rows, "Q_at_6mm": _q_at_6mm(six, per_run) if six else None}


def _orifice_row(r, s: dict) -> dict:
    """One row of an orifice series (``s``: its run_summary), summary.json's keys in their order."""
    rho = (s.get("steady") or {}).get("orifice_density_ratio") or {}
    rho_g = (s.get("steady") or {}).get("orifice_density_ratio_grain_mean") or {}
    if rho.get("value") is None:
        rho = {"value": s.get("orifice_density_ratio"), "stderr": None}
        rho_g = {"value": s.get("orifice_density_ratio_grain_mean"), "stderr": None}
    return {"run": r.name, "Do_m": r.params.orifice_diameter, "grains": s.get("grains"),
            "packing_key": r.params.packing_key(),
            "Q_total_stderr_kg_per_s": (None if s.get("Q_stderr_kg_per_s") is None else float(
                errors.total_stderr(s["Q_kg_per_s"], s["Q_stderr_kg_per_s"], errors.PACKING_TERM.relative))),
            "head_over_Ds": (s.get("steady") or {}).get("head_over_Ds"),
            "Q_kg_per_s": s["Q_kg_per_s"], "Q_stderr_kg_per_s": s.get("Q_stderr_kg_per_s"),
            "Q_over_Q_beverloo": s.get("Q_over_Q_beverloo"),
            "Q_over_Q_beverloo_stderr": (None if s.get("Q_stderr_kg_per_s") is None
                                         or s.get("Q_over_Q_beverloo") is None
                                         else s["Q_over_Q_beverloo"] * s["Q_stderr_kg_per_s"] / s["Q_kg_per_s"]),
            "rho_ratio": rho["value"], "rho_ratio_stderr": rho.get("stderr"),
            "rho_ratio_grain_mean": rho_g.get("value"), "rho_ratio_grain_mean_stderr": rho_g.get("stderr"),
            "mean_density_ratio": s.get("orifice_mean_density_ratio"),
            "bulk_density_kg_per_m3": s.get("bulk_density_kg_per_m3"),
            "bulk_packing_fraction": s.get("bulk_packing_fraction"),
            "core_packing_fraction": s.get("core_packing_fraction"),
            "rho_ratio_error": ((s.get("steady") or {}).get("orifice_density_error")
                                if rho.get("stderr") is None else None),
            "rho_ratio_short_blocks": rho["blocks"] if (rho.get("blocks") or {}).get("short") else None,
            "drifting": common.drifting(s["steady"]) if s.get("steady") else []}


def _q_at_6mm(six: list, per_run) -> dict:
    """Q at Do = 6 mm (the rows ``six``; replicates: their weighted mean) against the paper's, with the packing
    term (``_q_at_6mm_with_packing_term``) and v_o there."""
    q = np.array([x["Q_kg_per_s"] for x in six], float)
    se = np.array([x["Q_stderr_kg_per_s"] or np.nan for x in six], float)
    if len(six) > 1 and np.all(np.isfinite(se) & (se > 0)):     # replicates: their weighted mean
        w = 1.0 / se ** 2
        value, stderr = float(np.sum(w * q) / np.sum(w)), float(1.0 / math.sqrt(np.sum(w)))
        chi2 = float(np.sum(w * (q - value) ** 2))
    else:
        value, stderr, chi2 = float(q.mean()), (float(se[0]) if len(six) == 1 else None), None
    v_g = [per_run[x["run"]].get("orifice_velocity_grain_mean_m_per_s") for x in six]
    v_a = [per_run[x["run"]].get("orifice_velocity_m_per_s") for x in six]
    with_term = _q_at_6mm_with_packing_term(six, q, se) if np.all(np.isfinite(se) & (se > 0)) else None
    return {"value": value, "stderr": stderr, "paper": PAPER.Q_6mm_kg_per_s, "rows": len(six),
            "replicates_chi2": chi2, "with_packing_term": with_term,
            # v_o of the orifice profile over its window (the rows' mean): the paper's worked example's other number
            "v_o_grain_mean_m_per_s": float(np.mean(v_g)) if all(v is not None for v in v_g) else None,
            "v_o_area_mean_m_per_s": float(np.mean(v_a)) if all(v is not None for v in v_a) else None,
            "v_o_paper_m_per_s": PAPER.v_o_6mm_m_per_s}


def _q_at_6mm_with_packing_term(six: list, q, se, term: float | None = None) -> dict:
    """Q at Do = 6 mm over the packings of its rows with the packing term (default ``errors.PACKING_TERM``), and
    Q/Q_Beverloo there."""
    term = errors.PACKING_TERM.relative if term is None else term
    packs = [x["packing_key"] for x in six]
    m, e, c = errors.mean_over_packings(q, se, packs, term)
    return {"value": m, "stderr": e, "chi2": c, "packings": len(set(packs)),
            "term": term,
            "beverloo_ratio": float(np.mean([x["Q_over_Q_beverloo"] / x["Q_kg_per_s"] for x in six])) * m
            if all(x.get("Q_over_Q_beverloo") for x in six) else None}


def _render_orifice_rows(o):
    """An orifice series' rows in report.md: what rho_o/rho_b means, the table of the rows, the comparison with
    the paper's numbers, and the notes on rho_o's errors and on what drifts."""
    rows = o.get("orifice_rows") or []
    if not rows:
        return []
    lines = _orifice_rows_table(rows)
    lines += ["", "- " + "; ".join(x for x in _paper_comparison(rows, o.get("Q_at_6mm")) if x)]
    return lines + _orifice_row_notes(rows)


def _orifice_rows_table(rows) -> list:
    """What the columns mean, and the table of the rows."""
    lines = ["ρo/ρb = Q/(v_o Ao ρb), Ao = π Do²/4, with v_o the area mean of the profile v_o(r) (the paper's "
             "Appendix C) and, beside it, the mean over the grains in the slab of height d on the orifice (one "
             "reading of the paper's worked example, which gives its 0.55; a volume average of the slab is the "
             "other). Where the grains are sparser and slower at the rim the grain mean is the larger v_o and the "
             "smaller ρo/ρb.", "",
             "⟨ρ(r)⟩/ρb is the other quantity of the paper's Appendix C: the area mean of the density profile "
             "itself over the orifice (the paper: \"about ρb/3\", below its effective 0.55), counted as the "
             "profile counts it: grain centres in the slab of height d. With v_o the grain mean, Q/(v_o Ao) is "
             "that same mean density wherever Q equals the slab's flux (Σ m v_i / d per sample), so those two "
             "columns differ only by how Q is measured (exits against the slab): counted so, the grain-mean "
             "reading of the paper's example cannot give 0.55 and ρb/3 at once.", "",
             f"Q's errors are the run's own; in brackets with the packing term ({100 * errors.PACKING_TERM.relative:.2g} % "
             "of Q, `analysis/measures/errors.py`). Rows of one packing (its key's first 8 digits) share that term.", "",
             "| Do [mm] | grains | H / Ds | Q [g/s] | Q/Q_Bev | ρo/ρb (area mean v_o) | ρo/ρb (grain mean v_o) | "
             "⟨ρ(r)⟩/ρb | ρb [kg/m³] | φ bulk | φ core | packing |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for x in rows:
        lines.append(f"| {1e3 * x['Do_m']:g} | {x['grains'] or '–'} | {common.num(x['head_over_Ds'], '.2f')} | "
                     f"{common.num(1e3 * x['Q_kg_per_s'], '.3f', None if x['Q_stderr_kg_per_s'] is None else 1e3 * x['Q_stderr_kg_per_s'])}"
                     + (f" ({1e3 * x['Q_total_stderr_kg_per_s']:.3f})" if x.get("Q_total_stderr_kg_per_s") else "") + " | "
                     f"{common.num(x['Q_over_Q_beverloo'], err=x['Q_over_Q_beverloo_stderr'])} | "
                     f"{common.num(x['rho_ratio'], err=x['rho_ratio_stderr'])} | "
                     f"{common.num(x.get('rho_ratio_grain_mean'), err=x.get('rho_ratio_grain_mean_stderr'))} | "
                     f"{common.num(x.get('mean_density_ratio'))} | "
                     f"{common.num(x['bulk_density_kg_per_m3'], '.0f')} | {common.num(x['bulk_packing_fraction'])} | "
                     f"{common.num(x['core_packing_fraction'])} | {(x.get('packing_key') or '–')[:8]} |")
    return lines


def _paper_comparison(rows, q6) -> list:
    """The rows' rho_o/rho_b, <rho(r)>/rho_b and rho_b beside the paper's, then Q and v_o at Do = 6 mm
    (``_q_at_6mm_texts``); '' where there is nothing to say."""
    rho = [x["rho_ratio"] for x in rows if x["rho_ratio"] is not None]
    rho_g = [x["rho_ratio_grain_mean"] for x in rows if x.get("rho_ratio_grain_mean") is not None]
    rb = [x["bulk_density_kg_per_m3"] for x in rows if x["bulk_density_kg_per_m3"]]
    span = functools.partial(common.span, sep="–")
    ours = [f"area mean {span(rho)}" if rho else "", f"grain mean {span(rho_g)}" if rho_g else ""]
    ours = ", ".join(x for x in ours if x)
    md = [x["mean_density_ratio"] for x in rows if x.get("mean_density_ratio") is not None]
    paper = [f"paper: ρo/ρb = {PAPER.rho_ratio:g}" + (f" (ours {ours})" if ours else ""),
             f"⟨ρ(r)⟩/ρb about 1/3 (ours {span(md)})" if md else "",
             f"ρb = {PAPER.bulk_density:g} kg/m³ (ours {span(rb, '.0f')})" if rb else ""]
    return paper + (_q_at_6mm_texts(q6) if q6 else [])


def _q_at_6mm_texts(q6) -> list:
    """Q(Do = 6 mm) against the paper's, with the packing term, and v_o there against the paper's."""
    reps = (f", the weighted mean of {q6['rows']} rows (χ² = {q6['replicates_chi2']:.1f} between them, "
            f"{q6['rows'] - 1} dof)" if (q6.get("rows") or 1) > 1 and q6.get("replicates_chi2") is not None
            else (f", the mean of {q6['rows']} rows" if (q6.get("rows") or 1) > 1 else ""))
    texts = [f"Q(Do = 6 mm) = {1e3 * q6['paper']:.2f} g/s (ours {common.num(1e3 * q6['value'], '.3f', None if q6['stderr'] is None else 1e3 * q6['stderr'])} g/s{reps}, "
             f"{100 * (q6['value'] / q6['paper'] - 1):+.1f} %"
             + (f", {(q6['value'] - q6['paper']) / q6['stderr']:+.1f} of our errors; the paper quotes none"
                if q6.get("stderr") else "") + ")"]
    wt = q6.get("with_packing_term")
    if wt:
        shared = " (rows of one packing share it)" if wt["packings"] < q6["rows"] else ""
        line = (f"with the packing term ({100 * wt['term']:.2g} % of Q{shared}): Q(Do = 6 mm) = "
                f"{1e3 * wt['value']:.3f} ± {1e3 * wt['stderr']:.3f} g/s, "
                f"{(wt['value'] - q6['paper']) / wt['stderr']:+.1f} of those errors from the paper's")
        if wt.get("beverloo_ratio"):
            ratio_err = wt["beverloo_ratio"] * wt["stderr"] / wt["value"]
            line += (f"; Q/Q_Bev = {wt['beverloo_ratio']:.3f} ± {ratio_err:.3f}, "
                     f"{(wt['beverloo_ratio'] - 1) / ratio_err:+.1f} errors from Beverloo's k = {PAPER.k:g}")
        texts.append(line)
    if q6.get("v_o_grain_mean_m_per_s") is not None:
        texts.append(f"v_o(Do = 6 mm) = {q6['v_o_paper_m_per_s']:.4f} m/s over the slab of height d on the orifice "
                     f"(ours {q6['v_o_grain_mean_m_per_s']:.4f} m/s the grain mean, "
                     f"{100 * (q6['v_o_grain_mean_m_per_s'] / q6['v_o_paper_m_per_s'] - 1):+.1f} %; "
                     f"{q6['v_o_area_mean_m_per_s']:.4f} m/s the area mean; at each one's own Q, so the gap holds "
                     "Q's gap and ρo's)")
    return texts


def _orifice_row_notes(rows) -> list:
    """The rows whose rho_o/rho_b has no block error or short blocks, and those still moving."""
    moving = [(x["run"], x["drifting"]) for x in rows if x.get("drifting")]
    no_err = [(x["run"], x["rho_ratio_error"]) for x in rows if x.get("rho_ratio_error")]
    short = [(x["run"], x["rho_ratio_short_blocks"]) for x in rows if x.get("rho_ratio_short_blocks")]
    lines = []
    if no_err:
        lines += ["", "ρo/ρb without a block error (the value is the whole window's):"]
        lines += [f"- `{n}`: {why.split(': ', 1)[-1]}" for n, why in no_err]
    if short:
        lines += ["", f"ρo/ρb with its error from {steady.MIN_RING_BLOCKS} blocks shorter than Q's (fewer than "
                  f"{steady.MIN_RING_BLOCKS} of Q's blocks hold orifice samples: the profile window opened late). Each block "
                  f"is at least {1e3 * steady.MIN_SHORT_RING_BLOCK_S:g} ms and 5 correlation times of ρo's residual; on "
                  "the Ds = 30 mm Do = 9 and 10 mm rows, cut to the same late window, 13-sample blocks gave 1.8 and 0.85 × the "
                  f"error of Q's 21-sample ones, and from {steady.MIN_RING_BLOCKS} blocks an error is itself good to "
                  "about ± 30 %:"]
        lines += [f"- `{n}`: {b['count']} blocks of {1e3 * b['block_s']:.1f} ms (Q's: {b['q_block_samples']} samples) "
                  f"from t = {b['from_s']:.3f} s" for n, b in short]
    if moving:
        lines += ["", "Still moving over the steady window after their own transients (first third → last third, "
                  f"more than {steady.DRIFT_Z:g} errors apart; Q, M and the pressures checked): averages along a "
                  "relaxation, not steady values:"]
        lines += [f"- `{n}`: " + "; ".join(d) for n, d in moving]
    return lines


def _fit_tan_delta(group, per_run):
    # Walters against M: a steady row holds one M (its pressures are held against Walters at its head in
    # the steady tables), so only free discharges enter this fit
    press = [r for r in group if r.has(PRESSURE_COLUMNS) and not r.params.feed]
    if not press:
        return {}
    try:
        out = {"tan_delta_all_runs": fits.fit_tan_delta(press).as_dict()}
    except ValueError as exc:
        return {"tan_delta_all_runs": {"error": str(exc)}}
    for key in ("wall", "base"):
        try:
            out[f"tan_delta_all_runs_{key}"] = fits.fit_tan_delta(press, pressures=common.TAN_DELTA_FITS[key]).as_dict()
        except ValueError as exc:
            out[f"tan_delta_all_runs_{key}"] = {"error": str(exc)}
    return out


def _td_text(t) -> str:
    if "value" not in t:
        return f"not fitted ({t.get('error')})"
    nofit = fits.bound_text(t)
    if nofit:
        return f"{nofit}: Walters does not describe this pressure"
    se = t["stderr"]
    return f"{t['value']:.3f} ± {'–' if se is None or not math.isfinite(se) else f'{se:.3f}'}"


def _render_tan_delta(o):
    if "tan_delta_all_runs" not in o:
        return []
    lines = [f"- tanδ from ⟨σrr⟩ and base σzz (base force/As) together: {_td_text(o['tan_delta_all_runs'])} "
             f"(paper {PAPER.tan_delta:g})"]
    for key in ("wall", "base"):
        if f"tan_delta_all_runs_{key}" in o:
            lines.append(f"- tanδ from {common.TAN_DELTA_LABELS[key]}: {_td_text(o[f'tan_delta_all_runs_{key}'])}")
    return lines


def _fit_dissipation(group, per_run):
    # [wd] against M over a discharged-fraction window: free discharges only (a steady row holds one M; its
    # W_d/Q is held against [wd] at its head in the steady tables)
    en = [r for r in group if r.has(ENERGY_COLUMNS) and not r.params.feed]
    if not en:
        return {}
    wins = [tuple(per_run[r.name]["plateau_window_discharged_fraction"]) for r in en]
    window = (max(w[0] for w in wins), min(w[1] for w in wins))
    try:
        mu, al = fits.fit_dissipation(en, window=window)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return {"dissipation_fit_all_runs": {"error": str(exc)}}
    return {"dissipation_fit_all_runs": {"mu_I": mu.as_dict(), "alpha": al.as_dict(), "is_fit": mu.is_fit and al.is_fit}}


def _render_dissipation(o):
    if "dissipation_fit_all_runs" not in o:
        return []
    d = o["dissipation_fit_all_runs"]
    if "error" in d:
        return [f"- dissipation fit: not fitted ({d['error']})"]
    if not d.get("is_fit", True):        # a parameter at its bound: neither is a fit
        return [f"- dissipation fit: μ(I) {fits.bound_text(d['mu_I']) or 'not fitted'}, "
                f"α {fits.bound_text(d['alpha']) or 'not fitted'} (paper {PAPER.mu_I:g}, {PAPER.alpha:g})"]
    loose = any(not (x["stderr"] is not None and x["stderr"] < abs(x["value"])) for x in (d["mu_I"], d["alpha"]))
    return [f"- dissipation fit: μ(I) = {d['mu_I']['value']:.3f} ± {d['mu_I']['stderr']:.3f}, "
            f"α = {d['alpha']['value']:.2f} ± {d['alpha']['stderr']:.2f} (paper {PAPER.mu_I:g}, {PAPER.alpha:g})"
            + (" — unconstrained by these runs (error larger than the value)" if loose else "")]


def _series_label(fits: dict, runs) -> str:
    """A series by its silo, friction and flow mode: 'Ds = 10 mm, μ = 0.5, free'."""
    first = next(r for r in runs if r.name in fits["runs"]) if fits["runs"] else None
    mu = f", μ = {first.params.friction_grain:g}" if first is not None else ""
    mode = {True: ", steady", False: ", free"}.get(fits.get("steady_flow"), "")
    y = fits.get("young_modulus_Pa")
    soft = f", Y = {y / 1e6:g} MPa" if y and y != SiloParams().young_modulus else ""
    return f"Ds = {fits['silo_diameter_m'] * 1e3:g} mm{mu}{soft}{mode}"


def _fig_beverloo(group, result, summary, runs=()):
    table = orifice_table(group, summary["runs"])
    ck = (result["C_free"]["value"], result["k_free"]["value"]) if "C_free" in result else None
    others = []       # the smaller series, each drawn on its own (fitted apart, never mixed into the main one)
    for o in summary["across_runs"].get(studies.series_key(studies.get("orifice")) + "_other") or []:
        t = orifice_table([r for r in runs if r.name in o["runs"]], summary["runs"])
        if len(t):
            others.append((t, _series_label(o, runs)))
    return fig_beverloo(table, result["k_with_C_fixed"]["value"], ck, _series_label(result, runs), others)


def fig_beverloo(table, k_fit=None, Ck_fit=None, label=None, others=()):
    """Fig. 6: (a) Q against (Do/d - k)^{5/2} with Beverloo, C = pi sqrt2/8, for the main series (the
    largest silo); (b) Q / Q_Beverloo (C = pi sqrt2/8, the paper's k) against Do for it and for each
    of ``others`` ((table, label) of the smaller series, fitted on their own, never mixed).  ``label``:
    the main series' (its silo, say)."""
    plt = common.pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.5, 4.4))
    ds = label or "main series"
    k = k_fit if k_fit is not None else theory.PAPER.k
    x = (table["Do"] / table["d"] - k) ** 2.5
    ax.errorbar(x, table["Q"] * 1e3, yerr=table["Q_err"] * 1e3, fmt="o", label=f"DEM, {ds}")
    xs = np.linspace(0, max(x.max() * 1.1, 1), 100)
    rho, d = float(np.mean(table["rho_b"])), float(table["d"].iloc[0])
    # Q against x = (Do/d - k)^{5/2}: the orifice with that x is Do = d (x^{2/5} + k)
    ax.plot(xs, theory.beverloo_array(d * (xs ** 0.4 + k), d, rho, theory.C_CIRCLE, k) * 1e3, "-",
            label=f"Beverloo C = π√2/8, k = {k:.2f}" + (" (fit)" if k_fit is not None else ""))
    if Ck_fit is not None:
        C2, k2 = Ck_fit
        Do = table["Do"].to_numpy()
        order = np.argsort(Do)
        ax.plot(x.to_numpy()[order], theory.beverloo_array(Do[order], d, rho, C2, k2) * 1e3, "--",
                label=f"C = {C2:.3f}, k = {k2:.2f} both free")
    ax.set_xlabel(r"$(D_o/d - k)^{5/2}$")
    ax.set_ylabel("Q [g/s]")
    ax.set_title(f"(a) {ds}", fontsize=9)
    ax.legend(fontsize=8)
    drawn = set()
    for i, (t, name) in enumerate([(table, ds)] + list(others)):
        qb = theory.beverloo_array(t["Do"], t["d"], t["rho_b"], theory.C_CIRCLE, theory.PAPER.k)
        ok = np.asarray(qb) > 0                       # an orifice at or below k d has no Beverloo flow
        here = {round(float(x) * 1e3, 6) for x in t["Do"]}
        shift = 0.08 * i if here & drawn else 0.0     # a series at an orifice drawn already: a little to the right
        drawn |= here
        bx.errorbar(t["Do"][ok] * 1e3 + shift, (t["Q"] / qb)[ok], yerr=(t["Q_err"] / qb)[ok], fmt="os^v"[i % 4],
                    capsize=3, color=f"C{i}", label=f"DEM, {name}" + (f" (drawn at Do + {shift:g} mm)" if shift else ""))
    bx.axhline(1.0, color="gray", ls=":", label=f"Beverloo, C = π√2/8, k = {theory.PAPER.k:g} (paper)")
    bx.set_xlabel("Do [mm]")
    bx.set_ylabel("Q / Q_Beverloo")
    bx.set_title("(b) every orifice series, each at its own ρb (fitted apart)", fontsize=9)
    bx.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _fig_orifice_profiles(group, result, summary, runs=()):
    profiled = [r for r in group if r.orifice_profile is not None]
    if len(profiled) < 2:
        return None
    return fig_orifice_profiles(profiled, {r.name: summary["runs"][r.name].get("orifice_mean_density_ratio")
                                           for r in profiled})


def fig_orifice_profiles(runs, mean_density: dict | None = None):
    """Appendix C for a series: (a) v_o(r) / sqrt(g Do) and (b) rho(r) / rho_b = phi(r) rho_grain / rho_b
    against r / (Do/2) on the orifice plane, one line per run (its profile window's average);
    ``mean_density``: {run name: <rho(r)>/rho_b over the orifice}, drawn as each run's level in (b)."""
    plt = common.pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    runs = sorted((r for r in runs if r.orifice_profile is not None), key=lambda r: r.params.orifice_diameter)
    if not runs:
        raise ValueError("no run of the series logged an orifice profile")
    for i, run in enumerate(runs):
        prof, p = run.orifice_profile, run.params
        ro = 0.5 * p.orifice_diameter
        x = 0.5 * (prof["r_low_m"] + prof["r_high_m"]) / ro
        keep = x <= 1.5
        label = f"Do = {p.orifice_diameter * 1e3:g} mm"
        ax.plot(x[keep], prof["velocity_z_down_m_per_s"][keep] / math.sqrt(9.81 * p.orifice_diameter), "o-", ms=3,
                color=f"C{i}", label=label)
        bx.plot(x[keep], prof["packing_fraction"][keep] * p.grain_density / run.bulk_density, "o-", ms=3,
                color=f"C{i}", label=label)
        md = (mean_density or {}).get(run.name)
        if md is not None and np.isfinite(md):
            bx.plot([0, 1], [md, md], ":", color=f"C{i}", lw=1)
    for a in (ax, bx):
        a.axvline(1.0, color="gray", ls="--", lw=0.8)
        a.set_xlabel("r / (Do/2)")
        a.legend(fontsize=7)
    ax.set_ylabel(r"$v_o(r) / \sqrt{g D_o}$")
    ax.set_title("(a) downward velocity on the orifice plane", fontsize=9)
    bx.axhline(1.0 / 3.0, color="k", ls="-.", lw=0.8, label="ρb/3 (the paper's mean)")
    bx.set_ylabel("ρ(r) / ρb  (slab of height d)")
    bx.set_title("(b) density on the orifice plane; dotted: its mean over the orifice", fontsize=9)
    bx.legend(fontsize=7)
    fig.suptitle(f"Orifice profiles, {common.run_label(runs[0]).split(', ', 1)[1]}", fontsize=9)
    fig.tight_layout()
    return fig
