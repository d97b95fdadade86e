"""Pressures of steady rows at their heads against Walters, and of their settled fill against Janssen.

A steady row holds one column height H (its steady head), so it is one point of the paper's Fig. 4:
the base force / As against eq-szzo (Walters at zeta = H), the grains' mean sigma_zz over the bottom Rs
against Walters averaged over that layer, and <sigma_rr> of the wall against eq-walters2, with the
wall's stress band by band against Walters' sigma_rr(zeta) (the run summary's ``steady`` entry,
``analysis.measures.steady.summary``).  The row's first sample is its fill at rest, before the plug
opened: the base force over the base facets' area (As - Ao: the orifice's column stands on the plug)
and <sigma_rr> there are held against Janssen at rest (K = 1 - sin(delta), Jaky; tan(phi) by Jenike's
rule, as ``analysis.model.predict``) at the fill's height.
Registered in the orifice study (``analysis.studies``): ``fit``/``render`` and the figure ``figure``
(fig4_pressures_steady).
"""
from __future__ import annotations

import numpy as np

from analysis.model import predict, theory
from analysis.studies import common

PAPER = theory.PAPER
#: summary column -> short label of the comparisons at the head (``analysis.measures.pressure.BASE_COMPARISONS``)
AT_HEAD = {"base_force_per_silo_area_Pa": "base F/As ÷ eq-szzo",
           "bottom_sigma_zz_grains_Pa": "σzz grains 0–Rs ÷ Walters",
           "wall_sigma_rr_mean_Pa": "⟨σrr⟩ ÷ eq-walters2"}


def janssen_at_rest(run, summary: dict) -> dict:
    """The settled fill's base stress (base force / (As - Ao)) and <sigma_rr> (the run's first sample) against
    Janssen at rest at the fill's free-surface height: {column: {value_Pa, janssen_Pa, ratio}}."""
    p, ts = run.params, run.timeseries
    height = float(summary["fill_height_m"])
    inputs = predict.PredictInputs(silo_diameter=p.silo_diameter, orifice_diameter=p.orifice_diameter,
                                   fill_height=height, bulk_density=float(summary["bulk_density_kg_per_m3"]),
                                   grain_diameter=p.grain_diameter, mu_wall=p.friction_wall, gravity=p.gravity)
    depth = np.linspace(0.0, height, 401)
    sv, sh = predict.janssen_at_rest(depth, inputs)
    mean_wall = float((0.5 * (sh[1:] + sh[:-1]) * np.diff(depth)).sum() / height)       # trapezoids over the depth
    theory_pa = {"base_force_per_silo_area_Pa": float(sv[-1]), "wall_sigma_rr_mean_Pa": mean_wall}
    measured = {"base_force_per_silo_area_Pa": float(ts["base_force_N"].iloc[0]) / (p.silo_area - p.orifice_area),
                "wall_sigma_rr_mean_Pa": float(ts["wall_sigma_rr_mean_Pa"].iloc[0])}
    return {col: {"value_Pa": measured[col], "janssen_Pa": janssen, "ratio": measured[col] / janssen}
            for col, janssen in theory_pa.items()}


def fit(group, per_run) -> dict:
    """Each steady row with pressures: its head, the three comparisons at the head, its fill at rest."""
    rows = []
    for r in sorted(group, key=lambda r: r.params.orifice_diameter):
        s = per_run[r.name]
        st = s.get("steady") or {}
        press = st.get("pressures") or {}
        if not r.params.feed or not all(c in press for c in AT_HEAD):
            continue
        row = {"run": r.name, "Do_m": r.params.orifice_diameter, "Ds_m": r.params.silo_diameter,
               "head_over_Ds": st["head_over_Ds"],
               "at_head": {c: {k: press[c][k] for k in ("value", "stderr", "walters_Pa", "ratio", "ratio_stderr")}
                           for c in AT_HEAD}}
        try:
            row["at_rest"] = janssen_at_rest(r, s)
        except (KeyError, IndexError, predict.PredictError) as exc:      # no settled sample, or no Janssen for it
            row["at_rest_error"] = f"{type(exc).__name__}: {exc}"
        rows.append(row)
    return {"pressures_at_head": rows} if rows else {}


def render(o) -> list:
    rows = o.get("pressures_at_head")
    if not rows:
        return []
    lines = ["", "Pressures of the steady rows at their heads H against Walters (tanδ = "
             f"{PAPER.tan_delta:g}, tanφ by Jenike's rule), and of each row's settled fill (its first sample, plug "
             "closed) against Janssen at rest (K = 1 − sin δ) at the fill height; ± from block means. Figure "
             "`fig4_pressures_steady`: the wall's stress band by band.", "",
             "| run | H / Ds | " + " | ".join(AT_HEAD.values()) + " | at rest: base F/(As − Ao) ÷ Janssen | at rest: "
             "⟨σrr⟩ ÷ Janssen |", "|---|---|---|---|---|---|---|"]
    for row in rows:
        at = " | ".join(f"{row['at_head'][c]['ratio']:.3f} ± {row['at_head'][c]['ratio_stderr']:.3f}" for c in AT_HEAD)
        rest = row.get("at_rest")
        at_rest = (f"{rest['base_force_per_silo_area_Pa']['ratio']:.3f} | {rest['wall_sigma_rr_mean_Pa']['ratio']:.3f}"
                   if rest else f"- ({row.get('at_rest_error', 'no settled sample')}) | -")
        lines.append(f"| {row['run']} | {row['head_over_Ds']:.2f} | {at} | {at_rest} |")
    return lines


def figure(group, result, summary, runs=()):
    """fig4_pressures_steady: (a) each steady row's wall stress by band at its head, with Walters' sigma_rr(zeta)
    at that head; (b) the three comparisons at the head against Do, and the fills at rest against Janssen."""
    rows = result.get("pressures_at_head") or []
    if not rows:
        return None
    plt = common.pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.5, 4.4))
    for i, row in enumerate(rows):
        prof = (summary["runs"][row["run"]].get("steady") or {}).get("wall_profile") or {}
        if not prof:
            continue
        z = np.asarray(prof["band_z_mid_m"]) * 1e3
        ax.errorbar(np.asarray(prof["wall_sigma_rr_Pa"]), z, xerr=np.asarray(prof["wall_sigma_rr_stderr_Pa"]),
                    fmt="o", ms=3, color=f"C{i}", label=f"Do = {row['Do_m'] * 1e3:g} mm (H = {row['head_over_Ds']:.2f} Ds)")
        ax.plot(np.asarray(prof["walters_sigma_rr_Pa"]), z, "-", color=f"C{i}", lw=1)
    ax.set_xlabel("σrr on the wall [Pa]")
    ax.set_ylabel("height of the band above the base [mm]")
    ax.set_title("(a) wall stress by band at the steady head; lines: Walters σrr(ζ)", fontsize=9)
    ax.legend(fontsize=7)
    do = np.array([row["Do_m"] for row in rows]) * 1e3
    for k, (col, label) in enumerate(AT_HEAD.items()):
        bx.errorbar(do, [row["at_head"][col]["ratio"] for row in rows],
                    yerr=[row["at_head"][col]["ratio_stderr"] for row in rows], fmt="os^"[k] + "-", ms=4,
                    color=f"C{k}", label=f"flowing: {label}")
    for k, (col, label) in enumerate((("base_force_per_silo_area_Pa", "at rest: base F/(As − Ao) ÷ Janssen"),
                                      ("wall_sigma_rr_mean_Pa", "at rest: ⟨σrr⟩ ÷ Janssen"))):
        bx.plot(do, [row["at_rest"][col]["ratio"] if "at_rest" in row else np.nan for row in rows], "os"[k] + ":",
                mfc="none", color="k" if k else "gray", label=label)
    bx.axhline(1.0, color="k", lw=0.8)
    bx.set_xlabel("Do [mm]")
    bx.set_ylabel("measured / theory")
    bx.set_title("(b) at the head against Walters; the settled fill against Janssen", fontsize=9)
    bx.legend(fontsize=7, loc="center right")
    fig.suptitle(f"Pressures at size: Ds = {rows[0]['Ds_m'] * 1e3:g} mm steady rows", fontsize=10)
    fig.tight_layout()
    return fig
