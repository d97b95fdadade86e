"""The speed bench's sizes group: the bare silo at 3k to 35k grains, where each step's time goes, levers at size.

Run by ``silo-analysis speed --only sizes`` (``analysis.drivers.speed``); the tables and ``sizes.png`` are
part of its README.  Also the sampler's share by size, read from the committed runs (no new run).
"""
from __future__ import annotations

import json
import os

import numpy as np

from . import speed_profile
from .speed_stats import fmt as _fmt, median as _median, number as _number, paired_ratio

#: silos of the sizes table, each from a committed packing (results/packings): the default (3k), the
#: 4-Ds column (Ds 15 mm, z0 60 mm; 12k), the paper's silo at z0 = 1 Ds (23k: its steady rows) and 1.5 Ds (35k)
PROFILE_SIZES = {"3k": {}, "12k": {"silo_diameter": 0.015, "fill_height": 0.06, "orifice_diameter": 0.006},
                 "23k": {"silo_diameter": 0.03, "fill_height": 0.03, "orifice_diameter": 0.006},
                 "35k": {"silo_diameter": 0.03, "fill_height": 0.045, "orifice_diameter": 0.006}}
PROFILE_STEPS = {"3k": (1000, 4000), "12k": (1000, 2000), "23k": (500, 1000), "35k": (500, 1000)}
#: levers of the sizes table: (name, sizes, SiloParams changes, environment)
HUGE_PAGES_ENV = {"GLIBC_TUNABLES": "glibc.malloc.hugetlb=1"}
#: and speed_scenes.py options; the container rebuild (every 300 steps, each real contact's geometry and
#: physics given back as copies) is checked bit for bit in the first repeat (``check=1``)
SIZE_LEVERS = (("huge_pages", ("3k", "12k", "23k"), {}, HUGE_PAGES_ENV, {}),
               ("fast_preset", ("23k",), {"young_modulus": 7.0e6}, {}, {}),
               ("rebuild300_copy", ("3k", "35k"), {}, {}, {"recreate": "300", "history": "copy"}))


def size_of(row) -> str:
    """The size of a sizes-group row from its case name (``size_23k_huge_pages`` -> ``23k``)."""
    return str(row.get("case", "")).split("_")[1] if str(row.get("case", "")).startswith("size_") else ""


def run_sizes(b, repeats, sizes=tuple(PROFILE_SIZES)) -> None:
    """The sizes group: per size and repeat the bare silo (and, in the first repeat, a perf-profiled run
    of it), then each lever of ``SIZE_LEVERS`` that applies to the size, interleaved."""
    from yade_scripts.contract.params import SiloParams
    from analysis.paths import CACHE
    from .study_rows import make_packing
    for size, params in PROFILE_SIZES.items():       # first, every packing: restored where committed, else filled
        if size in sizes:
            for _, in_sizes, changes, _, _ in ((None, (size,), {}, None, None),) + SIZE_LEVERS:
                if size in in_sizes:
                    make_packing(SiloParams.from_dict(dict(params, **changes)), CACHE, 1)
    for rep in range(repeats):
        for size, params in PROFILE_SIZES.items():
            if size not in sizes:
                continue
            warm, steps = PROFILE_STEPS[size]
            if rep == 0:                  # perf's sampling costs a little: its own case, never in a ratio
                b.scene(f"size_{size}_profile", "sizes", rep, "bare", params, warm=warm, steps=steps, profile=True)
            b.scene(f"size_{size}", "sizes", rep, "bare", params, warm=warm, steps=steps)
            for name, sizes, changes, env, opts in SIZE_LEVERS:
                if size in sizes:
                    check = {"check": "1"} if rep == 0 and "recreate" in opts else {}
                    b.scene(f"size_{size}_{name}", "sizes", rep, "bare", dict(params, **changes), warm=warm,
                            steps=steps, env=env, **opts, **check)


# ---------------------------------------------------------------------------- tables


def write_top(path, case, data) -> None:
    """The functions with most samples of one profiled case (a small text file beside the tables)."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    lines = [f"# {case}: functions with most CPU-clock samples over the timed window (perf record, one thread)", ""]
    lines += [f"{pct:6.2f} %  {dso:<22} {sym[:110]}  [{speed_profile.part_of(dso, sym)}]"
              for pct, dso, sym in speed_profile.top_symbols(data, 20)]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def _profile_of(rows, case) -> dict:
    """The perf split of a case (its profiled repeat), or {}."""
    for r in rows:
        if r.get("group") == "sizes" and r.get("case") == case and r.get("profile"):
            return json.loads(r["profile"])
    return {}


def _profile_columns(rows, cases, least=0.02) -> list:
    """The parts of the profile table: those with at least ``least`` of some case's samples, largest
    first (the rest is summed into "rest")."""
    total: dict = {}
    for case in cases:
        for part, share in _profile_of(rows, case).items():
            if share >= least or part in total:
                total[part] = total.get(part, 0.0) + share
    return sorted(total, key=lambda k: -total[k])


def _rebuild_note(rows, case) -> str:
    """What a rebuild lever's check found: the largest difference of a contact's force one step after a
    rebuild against one step without it, and the rebuilds' share of the window."""
    sel = [r for r in rows if r.get("group") == "sizes" and r.get("case") == case and _number(r.get("rebuilds"))
           and r["rebuilds"] > 0]
    if not sel:
        return ""
    share = float(np.median([r["recreate_s"] / r["wall_s"] for r in sel]))
    note = f"; rebuilds {100 * share:.0f} % of the window"
    checked = [r for r in sel if _number(r.get("check_max_force_difference_N"))]
    if checked:
        r = checked[0]
        worst = r["check_max_force_difference_N"]
        note += (f"; one step after a rebuild, {int(r['check_contacts'])} contacts: " +
                 ("every force bit for bit the same" if worst == 0 and not r.get("check_only_one_side") else
                  f"largest force difference {worst:.3g} N, {int(r.get('check_only_one_side', 0))} contacts on one side only"))
    return note


def sizes_lines(rows) -> list:
    """The tables of the sizes group: cost by size, each lever at its size, the profile split."""
    sz = [r for r in rows if r.get("group") == "sizes" and r.get("status") == "ok"]
    if not sz:
        return []
    lines = ["## Cost by size (bare silo, one thread)", "",
             "Each size is a committed packing, discharging (plug open) after its warm-up steps; per-contact and "
             "per-grain costs are the engine times of the window over its steps. Medians over repeats.", "",
             "| size | grains | grain-steps/s | ms / step | real contacts / grain | candidates / real | "
             "InteractionLoop ns per candidate | InteractionLoop ns per real contact | Newton ns per grain | "
             "collider runs / 1000 steps | RSS MB |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for size in PROFILE_SIZES:
        sel = [r for r in sz if r["case"] == f"size_{size}"]
        if not sel:
            continue

        def med(f):
            v = [float(x) for x in map(f, sel) if _number(x) and np.isfinite(x)]
            return float(np.median(v)) if v else float("nan")
        n = med(lambda r: 0.5 * (r["grains_start"] + r["grains_end"]))
        loop = med(lambda r: r.get("engine_InteractionLoop_s", np.nan) / r["steps"])
        lines.append(f"| {size} | {_fmt(n)} | {_fmt(med(lambda r: r['grain_steps_per_s']))} | "
                     f"{_fmt(med(lambda r: 1e3 * r['wall_s'] / r['steps']))} | "
                     f"{_fmt(med(lambda r: r['real_contacts'] / r['grains_end']))} | "
                     f"{_fmt(med(lambda r: r['candidates'] / r['real_contacts']))} | "
                     f"{_fmt(1e9 * loop / med(lambda r: r['candidates']))} | "
                     f"{_fmt(1e9 * loop / med(lambda r: r['real_contacts']))} | "
                     f"{_fmt(med(lambda r: 1e9 * r.get('engine_newton_s', np.nan) / r['steps'] / r['grains_end']))} | "
                     f"{_fmt(med(lambda r: 1e3 * r['collider_runs'] / r['steps']))} | "
                     f"{_fmt(med(lambda r: r.get('rss_kb', np.nan) / 1e3))} |")
    lines += ["", "### Levers at size (one thread, interleaved with the size's own case; a ratio above 1 is faster)", "",
              "| lever | size | case / size (median, range, n) | huge-page-backed memory: case, size [MB] | what changes |",
              "|---|---|---|---|---|"]
    what = {"huge_pages": "glibc's malloc asks for transparent huge pages (`GLIBC_TUNABLES=glibc.malloc.hugetlb=1`); "
                          "the physics is untouched",
            "fast_preset": "Y = 7 MPa (`preset=fast`): per step the same cost or not; the steps per simulated second "
                           "fall by the time-step ratio sqrt(10) = 3.16"}
    for name, _, _, _, opts in SIZE_LEVERS:
        if "recreate" in opts:
            what[name] = (f"every {opts['recreate']} steps the container is emptied and rebuilt by the collider in one "
                          f"sweep, each real contact given back its {'own' if opts['history'] == 'reuse' else 'copied'} "
                          "geometry and physics; the rebuilds' time is in the window")
    for name, sizes, _, _, _ in SIZE_LEVERS:
        for size in sizes:
            m, lo, hi, n = paired_ratio(rows, f"size_{size}_{name}", f"size_{size}", "sizes")
            if not n:
                continue
            huge = [_median(rows, c, "sizes", "anon_huge_kb") / 1e3 for c in (f"size_{size}_{name}", f"size_{size}")]
            lines.append(f"| {name} | {size} | {_fmt(m)} ({_fmt(lo)}-{_fmt(hi)}, {n}) | {_fmt(huge[0])}, "
                         f"{_fmt(huge[1])} | {what.get(name, '')}{_rebuild_note(rows, f'size_{size}_{name}')} |")
    lines += ["", "### Where the time goes (share of CPU-clock samples over the window, `perf record`, first repeat)",
              "", "Unexported code: YADE functions without an exported symbol (inlined loop bodies, private "
              "helpers), counted with their library, not guessed into a part. Top functions per case: "
              "[`profiles/`](profiles/).", ""]
    cases = [f"size_{s}_profile" for s in PROFILE_SIZES]
    cols = _profile_columns(rows, cases)
    lines += ["| case | " + " | ".join(cols) + " | rest |", "|---" * (len(cols) + 2) + "|"]
    for case in cases:
        prof = _profile_of(rows, case)
        if prof:
            rest = 1.0 - sum(prof.get(c, 0.0) for c in cols)
            lines.append(f"| {case} | " + " | ".join(f"{100 * prof.get(c, 0.0):.1f} %" for c in cols) +
                         f" | {100 * rest:.1f} % |")
    lines.append("")
    return lines


def plot_sizes(res, rows) -> None:
    """sizes.png: grain-steps/s against grains (with the huge-page lever), and the profile split by size."""
    if not any(r.get("group") == "sizes" for r in rows):
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.8))
    for suffix, mk, label in (("", "o", "bare silo, -j1"), ("_huge_pages", "^", "huge pages")):
        xs, ys = [], []
        for size in PROFILE_SIZES:
            for r in rows:
                if r.get("group") == "sizes" and r.get("case") == f"size_{size}{suffix}" and r.get("status") == "ok":
                    xs.append(0.5 * (r["grains_start"] + r["grains_end"]))
                    ys.append(r["grain_steps_per_s"])
        ax.plot(xs, ys, mk, label=label, alpha=0.8)
    ax.set_xscale("log")
    import matplotlib.ticker as ticker
    ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    ax.set_xticks([2e3, 5e3, 1e4, 2e4, 4e4])
    ax.set_xlim(2e3, 4.5e4)
    ax.set_xlabel("grains")
    ax.set_ylabel("grain-steps / s (one thread)")
    ax.set_title("cost by size: each point one repeat")
    ax.legend()
    sizes = [s for s in PROFILE_SIZES if _profile_of(rows, f"size_{s}_profile")]
    cols = _profile_columns(rows, [f"size_{s}_profile" for s in sizes])
    bottom = np.zeros(len(sizes))
    for k, col in enumerate(cols + ["rest"]):
        vals = []
        for s in sizes:
            prof = _profile_of(rows, f"size_{s}_profile")
            vals.append(1.0 - sum(prof.get(c, 0.0) for c in cols) if col == "rest" else prof.get(col, 0.0))
        vals = np.array(vals)
        if vals.any():
            bx.bar(range(len(sizes)), vals, bottom=bottom, label=col, color=plt.cm.tab20(k))
            bottom += vals
    bx.set_xticks(range(len(sizes)))
    bx.set_xticklabels(sizes)
    bx.set_ylabel("share of CPU-clock samples")
    bx.set_title("where one step's time goes (perf record)")
    bx.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    fig.savefig(os.path.join(res, "sizes.png"), dpi=110, bbox_inches="tight")
    plt.close(fig)


def complete_runs(runs_dir) -> list:
    """(folder, meta.json) of every complete run folder under ``runs_dir``, in name order (unreadable ones left out)."""
    import glob
    out = []
    for path in sorted(glob.glob(os.path.join(runs_dir, "*", "meta.json"))):
        try:
            with open(path) as fh:
                meta = json.load(fh)
        except (OSError, ValueError):
            continue
        if meta.get("status") == "complete":
            out.append((os.path.dirname(path), meta))
    return out


def sampler_lines(runs_dir) -> list:
    """The sampler's share of the wall time by size, from the committed runs' meta.json (no new run):
    whether its O(N) Python passes grow with the scene faster than the steps do."""
    by = {}
    for _, meta in complete_runs(runs_dir):
        wall, py = meta.get("discharge_wall_time_s"), meta.get("python_sampling_time_s")
        n = meta.get("grains") or (meta.get("measured") or {}).get("grains")
        if not (wall and py and n):
            continue
        steps_per_sample = meta["parameters"]["sample_interval"] / meta["derived"]["timestep_s"]
        band = next(b for b in (1e3, 3e3, 1e4, 2e4, 3e4, 1e9) if n < b)
        by.setdefault(band, []).append((n, py / wall, steps_per_sample))
    if not by:
        return []
    lines = ["## The sampler at size (from the committed runs)", "",
             "`python_sampling_time_s / discharge_wall_time_s` of every complete run folder in `results/runs`: the "
             "per-sample Python passes over grains and contacts (ledgers, recorders) cost O(N) per sample, as the "
             "steps between samples do, so their share does not grow with the scene. Runs of other days and loads: "
             "shares only.", "", "| grains | runs | Python share (median, range) | steps per sample |",
             "|---|---|---|---|"]
    for band in sorted(by):
        v = by[band]
        shares = [x[1] for x in v]
        lines.append(f"| {min(x[0] for x in v):.0f}-{max(x[0] for x in v):.0f} | {len(v)} | "
                     f"{100 * np.median(shares):.1f} % ({100 * min(shares):.1f}-{100 * max(shares):.1f} %) | "
                     f"{np.median([x[2] for x in v]):.0f} |")
    return lines + [""]


#: the paper's steady row the fast preset is set against: Ds 30 mm, Do 6 mm, z0 = 1 Ds, mu 0.5, steady flow
PRESET_ROW = {"silo_diameter": 0.03, "orifice_diameter": 0.006, "fill_height": 0.03, "friction_grain": 0.5,
              "feed": True}


def _preset_rows(runs_dir) -> list:
    """(meta, summary, W_d/Q estimate or None) of every complete run of ``PRESET_ROW``, any Young's modulus."""
    from analysis.measures import steady
    from analysis.runs.io import load_run
    out = []
    for folder, meta in complete_runs(runs_dir):
        par = meta.get("parameters") or {}
        if any(par.get(k) != v for k, v in PRESET_ROW.items()):
            continue
        run = load_run(folder, snapshots=True)
        try:                          # rows stopped on Q's error may have fewer W_d/Q blocks: at least 5, said
            wdq = steady.steady_dissipation_ratio(run, min_blocks=5)
        except ValueError:
            wdq = None
        out.append((meta, steady.summary(run), wdq))
    return out


def preset_lines(runs_dir) -> list:
    """The fast preset at the paper's size: its Ds = 30 mm row beside the paper-material rows, with what
    each cost, and the difference with its error (each row's in-run error and, between packings, the
    packing term of ``analysis.measures.errors``)."""
    from analysis.measures.errors import PACKING_TERM, mean_over_packings
    rows = _preset_rows(runs_dir)
    materials = sorted({m["parameters"]["young_modulus"] for m, _, _ in rows})
    if len(materials) < 2:
        return []
    lines = ["## Fewer steps at the paper's size: the fast preset (Y = 7 MPa) against the paper's material", "",
             "Steady rows of Ds = 30 mm, Do = 6 mm, z0 = 1 Ds, mu = 0.5 (`results/runs`), each stopped when its Q had a "
             "2 % standard error (or at its flow time). CPU-h: the row's discharge wall time on one thread, on the day "
             "it ran (days differ by 2-3x here: the per-step cost of both materials measured side by side is the "
             "`fast_preset` lever above).", "",
             "| run | Y [MPa] | fill seed | feed seed | Q [g/s] | rho_o/rho_b | W_d/Q [J/kg] | flow [s] | steps | "
             "CPU-h |", "|---|---|---|---|---|---|---|---|---|---|"]
    by = {}
    for meta, s, wdq in rows:
        par = meta["parameters"]
        q, rho = s["Q_kg_per_s"], s["orifice_density_ratio"]
        by.setdefault(par["young_modulus"], []).append((par["fill_seed"], q, rho, wdq))
        lines.append(f"| `{meta['run_name']}` | {par['young_modulus'] / 1e6:g} | {par['fill_seed']} | "
                     f"{par['feed_seed'] or par['fill_seed']} | {1e3 * q['value']:.3f} ± {1e3 * q['stderr']:.3f} | "
                     f"{rho['value']:.3f} ± {rho['stderr']:.3f} | "
                     f"{f'{wdq.value:.4f} ± {wdq.stderr:.4f} ({wdq.note.rsplit(chr(44), 1)[-1].strip()})' if wdq is not None else '- (too few blocks)'} | "
                     f"{s['steady_from_s'] + s['steady_duration_s']:.3f} | {meta['steps']} | "
                     f"{meta['discharge_wall_time_s'] / 3600:.2f} |")
    paper, fast = max(materials), min(materials)
    lines += ["", "Means over each material's rows; between fills the packing term of Q "
              f"({100 * PACKING_TERM.relative:.2f} %, measured on the small silo) is added to each quantity, and rows of "
              "one fill share it.", "",
              "| quantity | fast / paper's material - 1 | difference / its error (packing term included) |",
              "|---|---|---|"]
    for label, k in (("Q", 1), ("rho_o/rho_b", 2), ("W_d/Q", 3)):
        means = []
        for y in (fast, paper):
            vals = [(row[0], row[k]) for row in by[y] if row[k] is not None]
            if not vals:
                break
            v = [x["value"] if isinstance(x, dict) else x.value for _, x in vals]
            e = [x["stderr"] if isinstance(x, dict) else x.stderr for _, x in vals]
            means.append(mean_over_packings(v, e, [s for s, _ in vals], PACKING_TERM.relative)[:2])
        if len(means) < 2:
            lines.append(f"| {label} | - | - |")
            continue
        (mf, ef), (mp, ep) = means
        d, de = mf / mp - 1.0, (mf / mp) * float(np.hypot(ef / mf, ep / mp))
        lines.append(f"| {label} | {100 * d:+.1f} ± {100 * de:.1f} % | {abs(d) / de:.1f} |")
    return lines + [""]
