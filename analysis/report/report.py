"""The analysis's two documents, assembled: summary.json's numbers (``build_summary``) and report.md
(``markdown``).

Per run: ``analysis.report.per_run.run_summary``.  Across runs, every study of
``analysis.studies.STUDIES`` contributes its largest series and the fits its entry names (``Study.fits``:
each computes numbers for the summary and renders its lines of the report).  A series fit uses only the
runs that pass ``series_refusal`` (clogged, intermittent, or with too short a steady window: the criteria
are ``steadiness.flow_steadiness``'s); the refused runs are listed by name with their reasons.
"""
from __future__ import annotations

import warnings

from analysis import studies
from analysis.measures import steadiness
from analysis.model import theory
from analysis.report import paper_table, run_sections
from analysis.report.per_run import run_summary
from analysis.studies import common
from analysis.studies.base import series_key
from yade_scripts.contract.params import SiloParams

PAPER = theory.PAPER


def _series_fits(study: studies.Study, group, per_run: dict) -> dict:
    accepted = [r for r in group if not per_run[r.name]["series_refusal"]]
    o = {"silo_diameter_m": group[0].params.silo_diameter, "grain_diameter_m": group[0].params.grain_diameter,
         "young_modulus_Pa": group[0].params.young_modulus,
         "steady_flow": bool(group[0].params.feed),
         "runs": [r.name for r in accepted],
         "refused": {r.name: per_run[r.name]["series_refusal"] for r in group if per_run[r.name]["series_refusal"]}}
    for fit in study.fits:
        if fit.per_row:
            o.update(fit.compute(accepted, per_run))
    if len({study.value(r.params) for r in accepted}) < 2:
        o["fits_skipped"] = (f"fewer than two values of {', '.join(study.varies)} among the "
                             f"{len(accepted)} accepted run(s)")
    else:
        for fit in study.fits:
            if not fit.per_row:
                o.update(fit.compute(accepted, per_run))
    return o


def across_runs(runs, per_run: dict, flagged=()) -> dict:
    """For each study with a series: its main series (``Study.main_series``: the largest silo), the runs
    refused from it and the fits; its other series (smaller silos, other materials, the other flow mode) under
    ``<study>_series_other``, each fitted on its own, never mixed with the main one.

    A series' fits use only the runs that ``series_refusal`` accepts, and need two distinct values of
    what the study varies among them.  ``refused``: {run name: [reasons]}.  ``flagged``: runs their
    resolution indicators flagged (kept out of ``runs``); a study with ``reads_flagged`` takes those it can
    read (``per_run`` has their summaries), and its series says which (``flagged_read``).
    """
    out = {}
    for study in studies.STUDIES:
        read = study.flagged_it_reads(flagged)
        pool = list(runs) + read
        group = study.main_series(pool)
        if not group:
            continue
        out[series_key(study)] = _series_fits(study, group, per_run)
        main = [r.name for r in group]
        others = [g for g in study.series(pool) if [r.name for r in g] != main]
        if others:
            out[series_key(study) + "_other"] = [_series_fits(study, g, per_run) for g in others]
        if study.compare is not None:
            out[series_key(study)].update(study.compare(out[series_key(study)], out.get(series_key(study) + "_other", [])))
        if study.every_run is not None:
            out[series_key(study)].update(study.every_run([r for r in pool if study.admits(r.params)]))
        for res in [out[series_key(study)]] + out.get(series_key(study) + "_other", []):
            used = [r.name for r in read if r.name in res["runs"]]
            if used:
                res["flagged_read"] = used
    return out


def series_result(across: dict, study, group) -> dict:
    """The fits of the series of ``study`` that holds the runs of ``group`` (the main one or a smaller
    silo's, ``across_runs``); {} when none does."""
    names = {r.name for r in group}
    key = series_key(study)
    for res in [across.get(key)] + list(across.get(f"{key}_other") or []):
        if res and names & (set(res.get("runs") or []) | set(res.get("refused") or {})):
            return res
    return {}


def build_summary(runs, flagged=()) -> dict:
    """{"paper": ..., "runs": {name: run_summary}, "across_runs": {f"{study}_series": ...}}.

    ``flagged``: the runs ``find_runs`` skipped as flagged; a study that reads some of them
    (``Study.reads_flagged``) fits them with its series, and their summaries are under ``flagged_runs_read``."""
    per_run, read = {}, {}
    names = {r.name for r in runs}
    flagged = [r for r in flagged if r.name not in names]      # a name is one run: the accepted one keeps it
    wanted = {r.name for study in studies.STUDIES for r in study.flagged_it_reads(flagged)}
    for r in list(runs) + [r for r in flagged if r.name in wanted]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            (read if r.name in wanted else per_run)[r.name] = run_summary(r)
    across = across_runs(runs, dict(per_run, **read), flagged)
    in_series = {name for res in across.values() for r in ([res] if isinstance(res, dict) else res)
                 for name in r.get("refused") or {}}
    refused = {name: s["series_refusal"] for name, s in per_run.items() if s["series_refusal"]}
    refused.update({name: s["series_refusal"] for name, s in read.items() if name in in_series})   # a read run its series refused
    out = {"paper": PAPER.as_dict(), "runs": per_run, "across_runs": across,
           "refused_runs": refused, "series_refusal_criteria": REFUSAL_CRITERIA}
    if read:
        out["flagged_runs_read"] = read
    return out


#: the criteria of ``series_refusal`` (summary.json and the report state them)
REFUSAL_CRITERIA = {
    "clogged": "no grain left over the second half of the run (more than 10 samples), ended short of its stop fraction",
    "block_s": steadiness.BLOCK_S, "max_block_cv": steadiness.MAX_BLOCK_CV, "min_block_over_median": steadiness.MIN_BLOCK_OVER_MEDIAN,
    "min_blocks": steadiness.MIN_BLOCKS, "max_relative_se": steadiness.MAX_RELATIVE_SE,
    "text": (f"the plateau window is cut into equal blocks of at least {steadiness.BLOCK_S:g} s; a run is refused as "
             f"intermittent when the coefficient of variation of the block flow rates exceeds {steadiness.MAX_BLOCK_CV:g} "
             f"or a block flows below {steadiness.MIN_BLOCK_OVER_MEDIAN:g} x the median block, and as too short with "
             f"fewer than {steadiness.MIN_BLOCKS} blocks or a relative standard error of Q above "
             f"{100 * steadiness.MAX_RELATIVE_SE:g} %"),
}


def markdown(summary: dict, skipped) -> str:
    """report.md from ``build_summary``'s summary and the runs ``find_runs`` skipped: the paper's numbers beside
    ours (``paper_table``), the runs table, the
    per-run sections (``run_sections``), each study's series (``Study.fits``' renders), the refused,
    flagged and skipped runs, in that order."""
    lines = ["# silo-dem analysis report", "",
             "Generated by `make analyse` from the complete runs in `results/runs`. Paper values from Darias, "
             f"Madrid & Pugnaloni (Ds = {PAPER.silo_diameter * 1e3:g} mm, z0 = 10 Ds, LIGGGHTS).", ""]
    lines += paper_table.lines(summary)
    lines += _runs_table_lines(summary)
    lines += run_sections.base_stress_lines(summary) + run_sections.pressure_ratio_lines(summary) + run_sections.ode_along_lines(summary)
    lines += _study_lines(summary)
    return "\n".join(lines + _excluded_runs_lines(summary, skipped))


def _runs_table_lines(summary: dict) -> list:
    """## Runs: one row per run, then what its columns are and the paper's values."""
    g = common.cell
    lines = ["## Runs", "", "| run | grains | ρb [kg/m³] | Q [g/s] | ±SE | ±SE with packing term | Q/Q_Bev | ρo/ρb | tanδ fit | "
             "W_d/W_g (plane) | W_out/W_g (plane) | W_d/W_g (all grains) | "
             "W_d/Q ÷ (wd) | Q_ODE/Q (Walters) | Q_ODE/Q (measured σ) | energy residual (all grains) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in summary["runs"].items():
        qcell = "clogged" if r.get("clogged") else g(r, 'Q_kg_per_s', '{:.4f}', 1e3)
        tdcell = run_sections.td_cell(r, "joint") if "tan_delta_fits" in r else g(r, 'tan_delta_fit', '{:.3f}')
        lines.append(f"| {name} | {r.get('grains')} | {g(r, 'bulk_density_kg_per_m3', '{:.0f}')} | "
                     f"{qcell} | {g(r, 'Q_stderr_kg_per_s', '{:.4f}', 1e3)} | {g(r, 'Q_total_stderr_kg_per_s', '{:.4f}', 1e3)} | "
                     f"{g(r, 'Q_over_Q_beverloo', '{:.3f}')} | {g(r, 'orifice_density_ratio', '{:.3f}')} | "
                     f"{tdcell} | {g(r, 'dissipated_fraction_of_gravity_work', '{:.3f}')} | "
                     f"{g(r, 'kinetic_out_fraction_of_gravity_work', '{:.3f}')} | "
                     f"{g(r, 'dissipated_all_fraction_of_gravity_work_all', '{:.3f}')} | "
                     f"{g(r, 'dissipation_model_paper_mean_ratio', '{:.3f}')} | {g(r, 'ode_walters_over_dem', '{:.3f}')} | "
                     f"{g(r, 'ode_measured_pressures_over_dem', '{:.3f}')} | {g(r, 'energy_residual', '{:+.4f}')} |")
    return lines + ["", "ρb: the paper's bulk density M0/(As × free-surface height), the free surface from the packing-"
                    "fraction profile (what Beverloo and the ODE use). "
                    "Q: linear fit of M(t) over the discharged fraction 0.15–0.75 (shrunk to 0.25–0.95 of what a "
                    "shorter run discharged), SE from 5 blocks. tanδ fit: ⟨σrr⟩ and base σzz (base force/As) together. "
                    "Energy: the system is the paper's, the grains whose centre is above the orifice plane z = 0: W_g is the "
                    "gravity work on them while above the plane, W_out the kinetic energy carried across it (net of grains "
                    "that came back), W_d the balance (Approach 2); W_d/W_g (all grains) is the same balance over every grain "
                    "of the simulation down to the removal plane. "
                    f"W_d/Q ÷ (wd): measured dissipated power per flow rate (plane system) over the paper's model with "
                    f"μ(I) = {PAPER.mu_I:g}, α = {PAPER.alpha:g} (Walters pressures, tanδ = {PAPER.tan_delta:g}). ρo/ρb: Q "
                    "over the profile window / (mean orifice velocity × Ao) / ρb. Q_ODE/Q: the ODE (diff) closed by Walters "
                    "or by the pressures this run measured (⟨σrr⟩ of the wall and, for σzz^o, the grains' mean σzz over the "
                    "bottom Rs, the paper's definition), over the DEM's Q, in the same window. Energy residual: (Approach 1 − "
                    "Approach 2)/Approach 2 where Approach 1 was tracked; YADE's counters see every contact, so Approach 2 "
                    "here is the all-grains balance.", "",
                    f"Paper: ρo/ρb = {PAPER.rho_ratio:g}, tanδ = {PAPER.tan_delta:g}, Q(Do = 6 mm) = "
                    f"{PAPER.Q_6mm_kg_per_s * 1e3:g} g/s, Q/Q_Bev ≈ 1 on the plateau, W_d/Q follows (wd) "
                    f"with μ(I) = {PAPER.mu_I:g} and α = {PAPER.alpha:g}.", ""]


def _study_lines(summary: dict) -> list:
    """One section per study with a series: its main series, then each other series fitted on its own."""
    lines = []
    a = summary["across_runs"]
    for study in studies.STUDIES:
        o = a.get(series_key(study))
        if o is None:
            continue
        lines += [f"## {study.title}" + _ds_label(o), ""]
        lines += _series_lines(study, o)
        for other in a.get(series_key(study) + "_other", []):
            lines += [f"### {study.title}{_ds_label(other)}: another series, fitted on its own", ""]
            lines += _series_lines(study, other)
    return lines


def _excluded_runs_lines(summary: dict, skipped) -> list:
    """The runs the series fits refused, the flagged runs used, and the runs ``find_runs`` skipped."""
    lines = ["## Runs refused by the series fits", "",
             f"Criteria: clogged ({REFUSAL_CRITERIA['clogged']}); {REFUSAL_CRITERIA['text']}.", ""]
    refused = summary.get("refused_runs") or {}
    lines += ([f"- `{n}`: " + "; ".join(why) for n, why in refused.items()] if refused else ["None."]) + [""]
    flagged = {n: r["flags"] for n, r in summary["runs"].items() if r.get("flags")}
    if flagged:
        lines += ["## Flagged runs (used: --allow-flagged)", "",
                  "Their resolution indicators are past the thresholds of `yade_scripts/contract/accuracy.py`: their "
                  "numbers may be off by more than the bench's accuracy.", ""]
        lines += [f"- `{n}`: " + "; ".join(why) for n, why in flagged.items()] + [""]
    read = {name: study for study in studies.STUDIES
            for res in [summary["across_runs"].get(series_key(study))] + list(summary["across_runs"].get(series_key(study) + "_other") or [])
            if res for name in res.get("flagged_read", [])}
    folders = {(summary.get("flagged_runs_read") or {}).get(name, {}).get("path"): name for name in read}
    if skipped:
        lines += ["## Skipped runs", ""]
        for p, why in skipped:
            name = folders.get(p)
            also = (f" (listed all the same by the study “{read[name].title}”, whose table says whether its flag "
                    "concerns the samples that study fits)") if name in read else ""
            lines.append(f"- `{p}`: {why}{also}")
        lines.append("")
    return lines


def _ds_label(o: dict) -> str:
    """The series' silo, its grains where they are not the paper's (Young's modulus) and, where the summary says,
    its flow mode."""
    mode = {True: " (steady flow)", False: " (free discharges)"}.get(o.get("steady_flow"), "")
    y = o.get("young_modulus_Pa")
    soft = f", Y = {y / 1e6:g} MPa (not the paper's grains)" if y and y != SiloParams().young_modulus else ""
    return (f", Ds = {1e3 * o['silo_diameter_m']:g} mm" if o.get("silo_diameter_m") else "") + soft + mode


def _series_lines(study: studies.Study, o: dict) -> list:
    lines = []
    if o.get("refused"):
        lines.append("Refused from this series' fits: " + "; ".join(
            f"`{n}` ({', '.join(why)})" for n, why in o["refused"].items()))
        lines.append("")
    for fit in study.fits:
        if fit.per_row:
            lines += fit.render(o) + [""]
    if o.get("fits_skipped"):
        lines.append(f"- no fits: {o['fits_skipped']}")
    else:
        for fit in study.fits:
            if not fit.per_row:
                lines += fit.render(o)
    lines.append("")
    return lines
