"""What the studies share: the markdown cells and texts of their fits, the drift of a steady row, the
tan(delta) fits of each run and series, a run's label and the figures' pyplot.

matplotlib loads in ``pyplot``, the first time a figure is drawn: computing the numbers and the
report never loads it.
"""
from __future__ import annotations

import math

from analysis.model import theory
from analysis.runs.io import Run

PAPER = theory.PAPER


def pyplot():
    """matplotlib's pyplot on the Agg backend, imported on the first figure (the registry and the
    report's numbers never load matplotlib)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def finite(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)


def cell(r: dict, k, fmt="{:.3g}", scale=1.0):
    v = r.get(k) if isinstance(k, str) else k
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    return fmt.format(v * scale) if ok else "–"


def num(x, fmt=".3f", err=None):
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x:{fmt}}" + ("" if err is None or not math.isfinite(err) else f" ± {err:{fmt}}")


def pm(r: dict, key: str, fmt: str = "{:.3f}") -> str:
    v, e = r.get(key), r.get(f"{key}_stderr")
    if v is None or not math.isfinite(v):
        return "–"
    return fmt.format(v) + ("" if e is None or not math.isfinite(e) else " ± " + fmt.format(e))


def span(v, fmt=".3f", sep=" to ") -> str:
    """'lo to hi' of values as formatted (one value where they print alike)."""
    lo, hi = f"{min(v):{fmt}}", f"{max(v):{fmt}}"
    return lo if lo == hi else f"{lo}{sep}{hi}"


def against(value, stderr, ref, ref_stderr=0.0, fmt=".3f") -> str:
    """How far a value is from a reference: the difference and, where errors are known, in combined errors."""
    diff = value - ref
    err = math.hypot(stderr or 0.0, ref_stderr or 0.0)
    if not (err > 0 and math.isfinite(err)):
        return f"{diff:+{fmt}}"
    return f"{diff:+{fmt}}, {diff / err:+.1f} " + ("combined errors" if ref_stderr else "of our errors")


#: a fit's chi^2 is flagged where its probability under the rows' errors is below that of a 3-sigma
#: (two-sided) excursion: the one k (or C, k) does not describe every row within Q's errors
CHI2_FLAG_P = 0.0027


def chi2_p(fit) -> float:
    from scipy.stats import chi2
    return float(chi2.sf(fit["chi2"], fit["dof"]))


def chi2_flag(fit, what: str) -> list:
    if not fit.get("dof") or chi2_p(fit) >= CHI2_FLAG_P:
        return []
    return [f"- the {what} fit's χ² has p = {chi2_p(fit):.1g} for {fit['dof']} degrees of freedom (below "
            f"{CHI2_FLAG_P:g}, a 3σ excursion): it does not describe every row within Q's errors; its errors are the "
            f"fit's with Q's errors as given, × √(χ²/dof) = {math.sqrt(fit['chi2'] / fit['dof']):.1f} if the misfit "
            "were noise"]


def goodness_text(fit, do=None) -> str:
    """'χ²/dof = …' of a weighted fit, with each row's residual in its errors where the Do are given."""
    if not fit.get("dof"):
        return ""
    text = f"χ²/dof = {fit['chi2']:.1f}/{fit['dof']}, p = {chi2_p(fit):.2g}"
    if do is not None:
        # by Do, rows of one Do in the order of the fit's runs (the table's order)
        text += "; Q − fit in Q's errors: " + ", ".join(
            f"{1e3 * d:g} mm {z:+.1f}" for d, z in sorted(zip(do, fit["residuals_in_errors"]), key=lambda t: t[0]))
    return f" ({text})"


def packing_term_lines(pt, what: str) -> list:
    """The fit again with the packing term in Q's errors (``errors.PACKING_TERM``), both bounds."""
    if not pt or not (pt.get("shared") or pt.get("independent")):
        return []
    lines = [f"- with the packing term ({100 * pt['packing_term']:.2g} % of Q, {pt['packings']} packing(s) in the "
             "series; `analysis/measures/errors.py`):"]
    for how, says in (("shared", "the rows of one packing share it (a common offset)"),
                      ("independent", "independent per row (the other bound)")):
        f = pt.get(how)
        if not f:
            continue
        f = f[-1] if isinstance(f, list) else f          # C and k free: k is the second
        lines.append(f"  - {says}: {what} = {f['value']:.3f} ± {f['stderr']:.3f} "
                     f"({against(f['value'], f['stderr'], PAPER.k, PAPER.k_stderr)})" + goodness_text(f))
    return lines


#: the three tan(delta) fits of each run and series: name -> pressures of ``fits.fit_tan_delta``
TAN_DELTA_FITS = {"joint": ("wall", "base"), "wall": ("wall",), "base": ("base",)}


TAN_DELTA_LABELS = {"joint": "⟨σrr⟩ and base σzz together", "wall": "⟨σrr⟩ alone",
                    "base": "base σzz (base force/As) alone"}


#: the steady summary's estimates checked for drift, with the names the report gives them
DRIFT_CHECKED = (("Q_kg_per_s", "Q", "{:.4g} kg/s"), ("mass_inside_kg", "M", "{:.4g} kg"),
                 ("base_force_per_silo_area_Pa", "base F/As", "{:.0f} Pa"),
                 ("bottom_sigma_zz_grains_Pa", "bottom σzz", "{:.0f} Pa"), ("wall_sigma_rr_mean_Pa", "⟨σrr⟩", "{:.0f} Pa"))


def drifting(st: dict) -> list:
    """What of a steady summary is still moving over its window (``steady.drift``): 'name a → b (z)'."""
    out = []
    for key, label, fmt in DRIFT_CHECKED:
        e = st.get(key) if key in ("Q_kg_per_s", "mass_inside_kg") else (st.get("pressures") or {}).get(key)
        d = (e or {}).get("drift") or {}
        if d.get("drifting"):
            out.append(f"{label} {fmt.format(d['first_third'])} → {fmt.format(d['last_third'])} (z = {d['z']:+.1f})")
    try:
        if out:          # how much of the column the window renewed: the fill's stress state goes with its grains
            renewed = st["Q_kg_per_s"]["value"] * st["steady_duration_s"] / st["mass_inside_kg"]["value"]
            out.append(f"the window passed {100 * renewed:.0f} % of the column's mass")
    except (KeyError, TypeError, ZeroDivisionError):
        pass
    return out


def run_label(run: Run) -> str:
    p = run.params
    return f"Do = {p.orifice_diameter * 1e3:g} mm, Ds = {p.silo_diameter * 1e3:g} mm, μ = {p.friction_grain:g}"


def same_silo(a: dict, b: dict) -> bool:
    """Whether two run summaries are of one silo: its size, orifice and grain friction and restitution."""
    keys = ("silo_diameter_m", "orifice_diameter_m", "orifice_shape", "friction_grain", "friction_wall", "restitution")
    return all(a.get(k) == b.get(k) for k in keys)
