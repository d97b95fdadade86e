"""Studies: the registry's tables are valid series; the driver resumes, and --status runs nothing."""
import glob
import json
import os
import subprocess
import time

import numpy as np
import pytest

from analysis import cli, paths, studies
from analysis.drivers import study, study_rows
from yade_scripts.contract import schema
from yade_scripts.contract.params import SiloParams
from yade_scripts.contract.words import split_words

TABLES = sorted(glob.glob(os.path.join(studies.TABLE_DIR, "*.table")))
#: single runs that a study uses but no series varies (the free discharge the head study is validated against)
SINGLE_TABLES = sorted(glob.glob(os.path.join(studies.TABLE_DIR, "single", "*.table")))
#: tables allowed below Nedderman's Ds >= 2.5 Do, and why: the paper's own friction silo (Ds 24 mm, Do 10 mm)
BELOW_NEDDERMAN = {"friction.table": 2.4, "head-friction.table": 2.4}
#: tables that hold several series of their study, and how many: the heads beside the friction series' rows, one
#: head series per friction coefficient (each joins that coefficient's 1.5-Ds row of friction.table); the surcharge's
#: smooth-wall series in the paper's grains, in grains 3 and 29 times stiffer, and on the rough wall
SERIES_PER_TABLE = {"head-friction.table": 3, "surcharge.table": 4}
STUDY_TABLES = [(s, size) for s in studies.STUDIES for size in s.sizes]


@pytest.mark.parametrize("table", TABLES + SINGLE_TABLES, ids=os.path.basename)
def test_every_row_is_valid_and_keeps_ds_over_2_5_do(table):
    header, rows = study_rows.read_table(table)
    assert rows and "description" in header
    names = set()
    ratio = BELOW_NEDDERMAN.get(os.path.basename(table), 2.5)
    for row in rows:
        p = study_rows.row_params(row)
        assert p.silo_diameter >= ratio * p.orifice_diameter - 1e-12
        names.add(p.name)
    assert len(names) == len(rows), "two rows would write the same run folder"


def test_every_table_belongs_to_a_study():
    registered = {os.path.basename(s.table_path(size)) for s, size in STUDY_TABLES}
    assert registered == {os.path.basename(t) for t in TABLES}


@pytest.mark.parametrize("st, size", STUDY_TABLES, ids=[f"{s.name}-{size}" for s, size in STUDY_TABLES])
def test_each_study_table_is_one_series_of_its_study(st, size):
    """The rows differ only in what the registry says the study varies (one series; or the number of series
    ``SERIES_PER_TABLE`` says, every row in one of them)."""
    rows = study_rows.read_table(st.table_path(size))[1]
    params = [study_rows.row_params(r) for r in rows]
    series = st.series(params)
    assert len(series) == SERIES_PER_TABLE.get(os.path.basename(st.table_path(size)), 1)
    assert sum(len(g) for g in series) == len(params)


def test_every_fit_and_figure_the_registry_names_exists():
    for st in studies.STUDIES:
        assert st.fits and all(callable(f.compute) and callable(f.render) for f in st.fits), st.name
        assert st.figures and all(callable(f.draw) for f in st.figures), st.name
        assert {f.name for f in st.figures} <= set(cli.figure_names()), st.name
    assert len({s.name for s in studies.STUDIES}) == len(studies.STUDIES)
    assert sum(s.overview for s in studies.STUDIES) == 1


def test_series_group_by_every_physics_field_but_the_varied_ones_and_by_flow_mode():
    orifice, friction = studies.get("orifice"), studies.get("friction")
    base = SiloParams()
    ps = [base.replace(orifice_diameter=do) for do in (4e-3, 5e-3, 6e-3)]
    other = [base.replace(orifice_diameter=do, restitution=0.9) for do in (4e-3, 5e-3)]
    lone = [base.replace(orifice_diameter=4e-3, grain_density=2600.0)]
    square = [base.replace(orifice_diameter=do, orifice_shape="square") for do in (4e-3, 5e-3)]
    reseeded = [base.replace(orifice_diameter=3.5e-3, fill_seed=7, stop_time=1.0)]
    series = orifice.series(ps + other + lone + square + reseeded)
    assert series == [ps + reseeded, other]      # seeds and stop criteria may differ; squares are not Beverloo's C
    assert orifice.main_series(ps + other) == ps
    paper = [base.replace(silo_diameter=30e-3, fill_height=45e-3, orifice_diameter=do) for do in (6e-3, 7e-3)]
    assert orifice.main_series(ps + paper) == paper        # the paper's silo leads, though it has fewer rows
    assert orifice.series(ps + paper) == [ps, paper]       # and the smaller silo stays a series of its own
    fast = [p.replace(young_modulus=7.0e6, fill_seed=s) for p in paper for s in (1, 2)]
    assert orifice.main_series(fast + paper) == paper       # the paper's material leads, though it has fewer rows
    assert orifice.series(fast + paper) == [fast, paper]
    fills = [paper[0].replace(young_modulus=7.0e6, fill_seed=s) for s in (1, 2, 3)]
    assert orifice.series(fills + paper) == [fills, paper]   # one Do on three fills: a series of its own fills
    assert orifice.series(fills[:1] + paper) == [paper]       # one Do on one fill: none
    assert friction.series(fills) == []                       # only the orifice study reads replicate fills
    steady = [p.replace(feed=True) for p in ps]
    assert orifice.series(ps + steady) == [ps, steady]                 # steady rows never join free discharges
    assert orifice.series(ps[:1] + steady[2:]) == []                   # one Do of each mode: no series
    fr = [base.replace(friction_grain=mu, friction_wall=mu) for mu in (0.1, 0.3)]
    unlinked = [base.replace(friction_grain=0.2, friction_wall=0.5)]
    assert friction.series(fr + unlinked + ps[:2]) == [fr]          # other orifices: another series
    assert friction.series(fr + ps) == [fr + ps[2:]]                  # the default run is mu = 0.5 of it
    assert friction.series(fr[:1]) == []
    with pytest.raises(KeyError, match="no study 'nope'"):
        studies.get("nope")
    with pytest.raises(ValueError, match="not SiloParams fields"):
        studies.Study(name="x", title="x", varies=("orifice_diamter",), tables=(), fits=(), figures=())


def test_runs_of_two_yade_versions_never_share_a_series():
    from types import SimpleNamespace
    orifice = studies.get("orifice")
    run = lambda do, v: SimpleNamespace(params=SiloParams().replace(orifice_diameter=do), meta={"yade": {"version": v}})
    old = [run(4e-3, "2023.02a"), run(5e-3, "2023.02a")]
    assert orifice.series(old) == [old]
    assert orifice.series([old[0], run(5e-3, "2024.1")]) == []          # one Do of each version: no series
    new = [run(4e-3, "2024.1"), run(6e-3, "2024.1")]
    assert orifice.series(old + new) == [old, new]


def test_the_driver_resolves_a_study_name_size_or_table_path(tmp_path):
    assert study_rows.resolve_table("orifice", "mini").endswith("orifice-mini.table")
    assert study_rows.resolve_table("orifice", "full").endswith(os.sep + "orifice.table")
    assert study_rows.resolve_table("friction", "pilot").endswith("friction-pilot.table")
    path = TABLES[0]
    assert study_rows.resolve_table(path) == path
    with pytest.raises(SystemExit, match="neither a study nor a table file"):
        study_rows.resolve_table("friction", "mini")
    with pytest.raises(SystemExit, match="neither a study nor a table file"):
        study_rows.resolve_table(str(tmp_path / "missing.table"))


def test_status_tells_complete_from_interrupted(tmp_path):
    p = study_rows.row_params({"orifice_diameter": "4e-3", "silo_diameter": "10e-3"})
    assert study_rows.status(str(tmp_path), p) == "missing"
    os.makedirs(tmp_path / p.name)
    (tmp_path / p.name / "meta.json").write_text(json.dumps({"status": "interrupted", "parameters": p.to_dict()}))
    assert study_rows.status(str(tmp_path), p) == "interrupted"
    (tmp_path / p.name / "meta.json").write_text(json.dumps({"status": "complete", "parameters": p.to_dict()}))
    assert study_rows.status(str(tmp_path), p) == "complete"
    (tmp_path / p.name / "meta.json").write_text(json.dumps({"status": "complete"}))      # no parameters: not this run
    assert study_rows.status(str(tmp_path), p) == study_rows.OTHER_RUN


def _mark(results, p, status):
    os.makedirs(os.path.join(results, p.name), exist_ok=True)
    with open(os.path.join(results, p.name, "meta.json"), "w") as fh:
        json.dump({"status": status, "parameters": p.to_dict()}, fh)


def test_status_flag_lists_every_row_and_runs_nothing(tmp_path, monkeypatch, capsys):
    def no_yade(*a, **kw):
        raise AssertionError(f"--status ran {a[0]}")
    monkeypatch.setattr(subprocess, "run", no_yade)
    results = str(tmp_path / "runs")
    rows = study_rows.read_table(studies.get("orifice").table_path("pilot"))[1]
    _mark(results, study_rows.row_params(rows[0]), "complete")
    _mark(results, study_rows.row_params(rows[1]), "interrupted")
    assert study.main(["orifice", "--size", "pilot", "--results", results, "--status"]) == 0
    out = capsys.readouterr().out
    for row, st in zip(rows, ["complete", "interrupted", "missing"]):
        assert f"{row['description']}: {study_rows.row_params(row).name} is {st}" in out
    assert "1 of 3 rows complete" in out
    assert not os.path.exists(tmp_path / "scratch")


def test_status_shows_how_far_an_interrupted_row_got(tmp_path, capsys):
    results = str(tmp_path / "runs")
    rows = study_rows.read_table(studies.get("orifice").table_path("pilot"))[1]
    p = study_rows.row_params(rows[1])
    _mark(results, p, "interrupted")
    folder = os.path.join(results, p.name)
    os.makedirs(os.path.join(folder, "checkpoint"))
    with open(os.path.join(folder, "checkpoint", "current.json"), "w") as fh:
        json.dump({"discharge_time_s": 0.4375, "time_s": 0.61, "iter": 90125, "written": "2026-12-14T22:00:00+0000"}, fh)
    with open(os.path.join(folder, "progress.json"), "w") as fh:
        json.dump({"time_s": 0.31, "discharged": 0.256}, fh)
    assert study.main(["orifice", "--size", "pilot", "--results", results, "--status"]) == 0
    out = capsys.readouterr().out
    assert (f"{p.name} is interrupted (checkpoint at discharge t = 0.4375 s (step 90125, written "
            "2026-12-14T22:00:00+0000): resumes from there; last seen at discharge t = 0.31 s, 25.6 % discharged)") in out


def test_the_driver_builds_each_packing_once_then_batches_the_incomplete_rows(tmp_path, monkeypatch):
    results = str(tmp_path / "runs")
    rows = study_rows.read_table(studies.get("orifice").table_path("pilot"))[1]
    params = [study_rows.row_params(r) for r in rows]
    _mark(results, params[0], "complete")
    calls = []

    def fake_run(cmd, check=False, env=None, **kw):
        calls.append((cmd, env))
        if cmd[0] == "yade-batch":            # the batch completes every pending row
            for p in params:
                _mark(results, p, "complete")
        return subprocess.CompletedProcess(cmd, 0)
    monkeypatch.setattr(subprocess, "run", fake_run)
    assert study.main(["orifice", "--size", "pilot", "--jobs", "1", "--results", results]) == 0
    fills = [c for c, _ in calls if c[0] == "yade"]
    assert len(fills) == 1                    # the pilot rows share one packing
    cmd = fills[0]
    assert cmd[:5] == ["yade", "-n", "-j", "1", "-x"] and cmd[5] == os.path.join(paths.REPO, "yade_scripts", "silo_run.py")
    assert cmd[-1] == "fill_only=1"
    values, opts = split_words(cmd[6:], {"cache_dir": "", "fill_only": "0"})
    assert SiloParams.from_dict(values) == params[1] and opts["fill_only"] == "1"
    for _, env in calls:
        assert env["PYTHONPATH"].split(os.pathsep)[0] == paths.REPO
    batch = [c for c, _ in calls if c[0] == "yade-batch"][0]
    pending = open(batch[-2]).read().splitlines()
    assert pending[0].split()[-2:] == ["results_dir", "cache_dir"]
    assert [line.split()[0] for line in pending[1:]] == [r["description"] for r in rows[1:]]


def test_a_rows_packing_comes_from_the_cache_then_a_committed_file_then_a_fill(tmp_path, monkeypatch):
    p = SiloParams()
    cache, committed = tmp_path / "cache", tmp_path / "packings"
    cache.mkdir(), committed.mkdir()
    monkeypatch.setattr(paths, "PACKINGS", str(committed))
    cmd = study_rows.fill_command(p, str(cache), 1)
    assert "fill_only=1" in cmd and cmd[-2] == f"cache_dir={cache}"                 # nothing anywhere: fill
    (committed / f"packing-{p.packing_key()}.npz").write_bytes(b"")
    cmd = study_rows.fill_command(p, str(cache), 1)
    assert cmd[-4:] == [study_rows.PACKINGS_TOOL, "restore", str(committed / f"packing-{p.packing_key()}.npz"),
                        str(cache)]                                                  # committed: restore
    (cache / f"packing-{p.packing_key()}.yade.gz").write_bytes(b"")
    assert study_rows.fill_command(p, str(cache), 1)[-3] == "restore"                    # a scene without its note is not cached
    (cache / f"packing-{p.packing_key()}.json").write_text("{}")
    assert study_rows.fill_command(p, str(cache), 1) == []                               # cached: nothing to do


def test_the_cost_table_predicts_every_row_left_and_the_smaller_orifice_costs_more(tmp_path):
    from analysis.drivers import costs
    rows = costs.collect(str(tmp_path / "runs"))                  # nothing run: every row is left
    model = costs.predict(rows, str(tmp_path / "cache"), {})
    assert all(r["status"] == "missing" and r["predicted_cpu_h"] > 0 for r in rows)
    full = {r["row"]: r for r in rows if r["study"] == "orifice" and r["size"] == "full"}
    run = {k: r["predicted_run_cpu_h"] for k, r in full.items()}
    assert run["Do6mm"] > run["Do8mm"] > run["Do10mm"]              # fewer exits per second at a smaller orifice
    fill = {k: r["predicted_fill_cpu_h"] for k, r in full.items()}
    assert [fill[k] > 0 for k in ("Do10mm", "Do9mm", "Do8mm", "Do7mm", "Do6mm")] == [True, False, False, False, False]
    assert fill["Do10mm_fill2"] > 0 and fill["Do10mm_fill3"] > 0                   # a packing each (once per packing)
    costs.write(rows, model, str(tmp_path / "out"))
    text = (tmp_path / "out" / "README.md").read_text()
    assert "predicted for the rows left" in text and text.count("| orifice full |") == 7


def test_rows_runs_only_the_rows_named_and_refuses_an_unknown_one(tmp_path, monkeypatch, capsys):
    results = str(tmp_path / "runs")
    rows = study_rows.read_table(studies.get("friction").table_path("full"))[1]
    chosen = [r for r in rows if r["description"] in ("mu0.1", "mu1.0")]
    calls = []

    def fake_run(cmd, check=False, env=None, **kw):
        calls.append(cmd)
        if cmd[0] == "yade-batch":
            for r in chosen:
                _mark(results, study_rows.row_params(r), "complete")
        return subprocess.CompletedProcess(cmd, 0)
    monkeypatch.setattr(subprocess, "run", fake_run)
    assert study.main(["friction", "--size", "full", "--jobs", "1", "--results", results, "--rows", "mu1.0,mu0.1"]) == 0
    assert len([c for c in calls if c[0] == "yade"]) == 2            # one fill per friction coefficient, the chosen ones
    batch = [c for c in calls if c[0] == "yade-batch"][0]
    assert os.path.basename(batch[-2]) == "friction.mu1.0+mu0.1.pending.table"   # two drivers on one table do not collide
    assert [line.split()[0] for line in open(batch[-2]).read().splitlines()[1:]] == ["mu0.1", "mu1.0"]   # table order
    capsys.readouterr()
    assert study.main(["friction", "--size", "full", "--results", results, "--rows", "mu0.1", "--status"]) == 0
    out = capsys.readouterr().out
    assert "mu0.1:" in out and "mu0.5:" not in out and "1 of 1 rows complete" in out
    with pytest.raises(SystemExit, match=r"--rows mu0\.6: not a row of .*friction\.table; its rows are mu0\.5, mu0\.1"):
        study.main(["friction", "--size", "full", "--results", results, "--rows", "mu0.1,mu0.6"])


def test_a_row_the_queue_holds_is_not_run_by_the_study_driver(tmp_path, monkeypatch, capsys):
    results = str(tmp_path / "runs")
    rows = study_rows.read_table(studies.get("friction").table_path("full"))[1]
    held_row = next(r for r in rows if r["description"] == "mu0.1")
    lock = study_rows.Lock(str(tmp_path / "scratch" / "queue" / f"{study_rows.row_params(held_row).name}.lock"))
    assert lock.acquire("core 0")
    calls = []

    def fake_run(cmd, check=False, env=None, **kw):
        calls.append(cmd)
        if cmd[0] == "yade-batch":
            _mark(results, study_rows.row_params(next(r for r in rows if r["description"] == "mu1.0")), "complete")
        return subprocess.CompletedProcess(cmd, 0)
    monkeypatch.setattr(subprocess, "run", fake_run)
    free_lock = study_rows.row_lock(results, study_rows.row_params(next(r for r in rows if r["description"] == "mu1.0")))
    seen = {}
    real_run = fake_run

    def batch_sees_lock(cmd, check=False, env=None, **kw):
        if cmd[0] == "yade-batch":
            seen["held"] = free_lock.holder() is not None        # the driver holds the row it runs
        return real_run(cmd, check=check, env=env, **kw)
    monkeypatch.setattr(subprocess, "run", batch_sees_lock)
    try:
        # mu1.0 ran and completed, mu0.1 is left to the queue: incomplete, exit status 1
        assert study.main(["friction", "--size", "full", "--jobs", "1", "--results", results, "--rows", "mu0.1,mu1.0"]) == 1
        out = capsys.readouterr()
        assert f"held by the row queue, process {os.getpid()}: not run here" in out.out
        assert "held by the row queue: " in out.err
        batch = [c for c in calls if c[0] == "yade-batch"][0]
        assert [line.split()[0] for line in open(batch[-2]).read().splitlines()[1:]] == ["mu1.0"]   # only the free row
        assert len([c for c in calls if c[0] == "yade"]) == 1            # and only its fill
        assert seen["held"] and free_lock.holder() is None               # held during the batch, released after
        assert study.main(["friction", "--size", "full", "--results", results, "--rows", "mu0.1,mu1.0", "--status"]) == 0
        assert "1 of 2 rows complete, 1 held by the row queue" in capsys.readouterr().out
        assert study.main(["friction", "--size", "full", "--results", results, "--rows", "mu0.1"]) == 1
        assert "nothing to run here: the rows left are held by the row queue" in capsys.readouterr().out
    finally:
        lock.release()


def test_the_speed_model_is_fitted_to_one_thread_rows_only(tmp_path):
    from analysis.drivers import costs
    from yade_scripts.contract.params import SiloParams
    one = [{"status": "complete", "grains": n, "threads": 1, "grain_steps_per_s": 2.8e6 * n ** -0.25,
            "params": SiloParams()} for n in (1000, 4000, 16000)]
    two = {"status": "complete", "grains": 8000, "threads": 2, "grain_steps_per_s": 5.0e5,   # resumed on -j2
           "params": SiloParams()}
    model = costs.predict(one + [two], str(tmp_path / "cache"), {})
    assert "3 complete rows" in model["speed_law"] and "N^-0.250" in model["speed_law"]


def test_a_reused_fill_is_charged_once_from_its_note_and_its_settle_phase_calibrates_the_speed(tmp_path, monkeypatch):
    import json
    from analysis.drivers import costs
    orifice = {r["description"]: study_rows.row_params(r) for r in study_rows.read_table(studies.get("orifice").table_path("pilot"))[1]}
    friction = {r["description"]: study_rows.row_params(r) for r in study_rows.read_table(studies.get("friction").table_path("full"))[1]}
    results, cache, committed = tmp_path / "runs", tmp_path / "cache", tmp_path / "packings"
    cache.mkdir()
    committed.mkdir()
    monkeypatch.setattr(paths, "PACKINGS", str(committed))          # nothing of the real repository's

    def note(p, wall, **more):
        return dict({"packing_key": p.packing_key(), "grains": 18000, "poured": 20000,
                     "phase_wall_time_s": {"pour": wall - 1000.0, "settle": 1000.0}, "phase_steps": {"settle": 5000}},
                    **more)

    def commit(n):
        np.savez_compressed(committed / f"packing-{n['packing_key']}.npz", position_m=np.zeros((1, 3)),
                            radius_m=np.zeros(1), note=np.array(json.dumps(n)))
    mu01, mu05, mu02 = friction["mu0.1"], friction["mu0.5"], friction["mu0.2"]
    commit(note(mu01, 2800.0))
    (cache / f"packing-{mu01.packing_key()}.json").write_text(json.dumps(note(mu01, 99.0)))   # a restore's copy
    commit(note(mu05, 3600.0))
    (cache / f"packing-{mu02.packing_key()}.json").write_text(json.dumps(note(mu02, 1800.0, threads=2)))
    (committed / "packing-broken.npz").write_text("not an npz")                  # skipped, not fatal
    notes = costs.packing_notes(str(cache))
    assert sorted(notes) == sorted(p.packing_key() for p in (mu01, mu05, mu02))
    assert sum(notes[mu01.packing_key()]["phase_wall_time_s"].values()) == 2800.0    # the committed note wins
    pilot = orifice["Do4mm"].packing_key()                       # the pilot orifice rows share one packing
    assert orifice["Do4.5mm"].packing_key() == pilot and orifice["Do5mm"].packing_key() == pilot
    commit(note(orifice["Do4mm"], 720.0))
    notes = costs.packing_notes(str(cache))
    for p in (mu01, mu05, mu02, orifice["Do4mm"], orifice["Do4.5mm"]):      # each reused its packing
        folder = results / p.name
        folder.mkdir(parents=True)
        (folder / "meta.json").write_text(json.dumps({"status": "complete", "threads": 1, "wall_time_s": 3600.0,
                                                     "packing_reused": True, "parameters": p.to_dict()}))
    out = costs.collect(str(results), notes)
    by = {(r["study"], r["size"], r["row"]): r for r in out}
    assert by["friction", "full", "mu0.1"]["fill_cpu_h"] == pytest.approx(2800.0 / 3600.0)   # one core
    assert by["friction", "full", "mu0.2"]["fill_cpu_h"] == pytest.approx(2 * 1800.0 / 3600.0)  # two threads
    charged = [r for r in out if r.get("fill_cpu_h") and r["params"].packing_key() == pilot]
    assert len(charged) == 1 and charged[0]["row"] == "Do4mm"       # a shared packing: once, on the first row
    model = costs.predict(out, str(cache), notes)
    assert "3 fills' settle phases" in model["speed_law"]           # the two-thread fill calibrates no speed
    costs.write(out, model, str(tmp_path / "out"))
    text = (tmp_path / "out" / "README.md").read_text()
    # five 1-h rows; fills 0.78 + 1.0 + 1.0 + 0.2 = 2.98 h
    assert "**8.0** (5.0 in their runs; 3.0 in the fills they reused" in text


def test_a_fill_paid_in_a_rows_own_wall_time_is_not_charged_again_whatever_the_table_order(tmp_path, monkeypatch):
    import json
    from analysis.drivers import costs
    orifice = [study_rows.row_params(r) for r in study_rows.read_table(studies.get("orifice").table_path("pilot"))[1]]
    committed = tmp_path / "packings"
    committed.mkdir()
    monkeypatch.setattr(paths, "PACKINGS", str(committed))
    n = {"packing_key": orifice[0].packing_key(), "grains": 2000, "phase_wall_time_s": {"pour": 900.0}}
    np.savez_compressed(committed / f"packing-{n['packing_key']}.npz", position_m=np.zeros((1, 3)),
                        radius_m=np.zeros(1), note=np.array(json.dumps(n)))
    for p, reused in zip(orifice, (True, False, True)):          # the second row filled it, in its own run
        folder = tmp_path / "runs" / p.name
        folder.mkdir(parents=True)
        (folder / "meta.json").write_text(json.dumps({"status": "complete", "threads": 1, "wall_time_s": 3600.0,
                                                     "packing_reused": reused, "parameters": p.to_dict()}))
    out = costs.collect(str(tmp_path / "runs"), costs.packing_notes(str(tmp_path / "cache")))
    assert not any(r.get("fill_cpu_h") for r in out)
    # a meta that lost packing_reused (its first stretch killed before it was written) is not known to have
    # filled: the fill on record is charged once, on the first row
    for p, reused in zip(orifice, (None, None, True)):
        meta = {"status": "complete", "threads": 1, "wall_time_s": 3600.0, "parameters": p.to_dict()}
        if reused is not None:
            meta["packing_reused"] = reused
        (tmp_path / "runs" / p.name / "meta.json").write_text(json.dumps(meta))
    out = costs.collect(str(tmp_path / "runs"), costs.packing_notes(str(tmp_path / "cache")))
    assert [r["run"] for r in out if r.get("fill_cpu_h")] == [orifice[0].name]
    assert sum(r.get("fill_cpu_h") or 0 for r in out) == pytest.approx(900.0 / 3600.0)


def test_run_yade_restores_a_committed_packing_only_when_the_cache_lacks_it(tmp_path, monkeypatch, capsys):
    from analysis.drivers import packing_for
    committed = tmp_path / "packings"
    committed.mkdir()
    monkeypatch.setattr(paths, "PACKINGS", str(committed))
    calls = []
    monkeypatch.setattr(subprocess, "run", lambda cmd, **kw: calls.append(cmd) or subprocess.CompletedProcess(cmd, 0))
    words = [f"results_dir={tmp_path / 'runs'}", "timing=1", "orifice_diameter=0.005"]   # a run option is ignored
    p, cache, cmd = packing_for.plan(words)
    assert p.orifice_diameter == 0.005 and cache == str(tmp_path / "cache")
    assert cmd == [] and packing_for.main(words) == 0 and calls == []        # nothing committed: silo_run fills
    npz = committed / f"packing-{p.packing_key()}.npz"
    npz.write_bytes(b"")
    assert packing_for.main(words) == 0
    assert len(calls) == 1 and calls[0][5:8] == [study_rows.PACKINGS_TOOL, "restore", str(npz)]
    assert calls[0][8] == str(tmp_path / "cache") and "restoring the committed packing" in capsys.readouterr().out
    for ext in (".yade.gz", ".json"):                                          # cached: nothing to do
        (tmp_path / "cache" / f"packing-{p.packing_key()}{ext}").write_text("x")
    assert packing_for.plan(words)[2] == [] and packing_for.main(words) == 0 and len(calls) == 1
    assert packing_for.main(["results_dir"]) == 2 and packing_for.main(["fill_height=-1"]) == 2


def test_every_committed_packing_is_this_fill_codes_and_every_paper_size_row_has_one():
    """A committed packing is refused once its key no longer follows from its parameters (the key digests
    the fill code, ``yade_scripts/sim/packing.py`` and ``scene.py``): an edit there orphans every one of
    them, and a paper-size row would then refill (about 30 min of one core per packing).  This test says
    so at once; after a deliberate change, refill and re-export the packings (``make export-packing``)."""
    import warnings
    files = sorted(glob.glob(os.path.join(paths.PACKINGS, "packing-*.npz")))
    assert files, f"no committed packing under {paths.PACKINGS}"
    orphans = []
    for path in files:
        with np.load(path, allow_pickle=False) as z:
            note = json.loads(str(z["note"]))
        key = os.path.basename(path)[len("packing-"):-len(".npz")]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # a narrow silo's Nedderman warning
            now = SiloParams(**note["parameters"]).packing_key()
        if not key == note["packing_key"] == now:
            orphans.append(f"{os.path.basename(path)} (now {now})")
    assert not orphans, "committed packings this fill code no longer makes: " + ", ".join(orphans)
    committed = {os.path.basename(f)[len("packing-"):-len(".npz")] for f in files}
    for name in ("orifice", "friction"):
        for row in study_rows.read_table(studies.get(name).table_path("full"))[1]:
            assert study_rows.row_params(row).packing_key() in committed, (name, row["description"])


def test_two_thread_rows_give_the_speedup_and_the_wall_hours_of_the_rows_left(tmp_path):
    from analysis.drivers import costs
    from yade_scripts.contract.params import SiloParams
    law = lambda n: 2.8e6 * n ** -0.25
    one = [{"status": "complete", "grains": n, "threads": 1, "grain_steps_per_s": law(n),
            "params": SiloParams()} for n in (1000, 4000, 16000)]
    steady2 = [{"status": "complete", "grains": n, "threads": 2, "grain_steps_per_s": f * law(n),
                "params": SiloParams(feed=True)} for n, f in ((8000, 1.5), (20000, 1.7), (30000, 1.8))]
    free2 = {"status": "complete", "grains": 8000, "threads": 2, "grain_steps_per_s": 0.5 * law(8000),
             "params": SiloParams()}                          # a free discharge's draining column: not counted
    resumed = {"status": "complete", "grains": 8000, "threads": 2, "grain_steps_per_s": 0.9 * law(8000), "resumes": 1,
               "params": SiloParams(feed=True)}                # its stretches may have had other threads
    left = [{"status": "missing", "params": SiloParams(feed=True)}]
    model = costs.predict(one + steady2 + [free2, resumed] + left, str(tmp_path / "cache"), {})
    assert model["two_thread_rows"] == 3 and abs(model["two_thread_speedup"] - 1.7) < 1e-9     # the median
    r = left[0]
    assert abs(r["predicted_wall_h_2_threads"] - (r["predicted_run_cpu_h"] / 1.7 + r["predicted_fill_cpu_h"])) < 1e-12
    none = costs.predict(one + [free2] + [{"status": "missing", "params": SiloParams(feed=True)}],
                         str(tmp_path / "cache"), {})
    assert none["two_thread_speedup"] is None
    unfitted = costs.predict(one[:1] + steady2, str(tmp_path / "cache"), {})     # one point: no law to compare with
    assert unfitted["two_thread_speedup"] is None
    for i, x in enumerate(one + steady2 + left):
        x.update(study="orifice", size="full", row=f"r{i}", run=f"run{i}")
    costs.write(one + steady2 + left, model, str(tmp_path / "out"))
    assert "1.70 × the one-thread law" in (tmp_path / "out" / "README.md").read_text()


def test_a_resumed_rows_cpu_hours_count_each_stretchs_threads_where_its_meta_records_them(tmp_path):
    """Stretches: 1000 s on one thread, then 2000 s on two (resumed at the checkpoint's wall clock 1000 s):
    5000 thread-seconds over 3000 s of discharge; a row whose stretches all ran on two counts for the
    two-thread speed-up though resumed; an older meta (no stretch threads) keeps its last stretch's."""
    from analysis.drivers import costs
    from yade_scripts.contract.params import SiloParams
    meta = {"threads": 2, "first_stretch_threads": 1, "discharge_wall_time_s": 3000.0, "wall_time_s": 3000.0,
            "resumes": [{"threads": 2, "wall_time_at_resume_s": 1000.0, "wall_time_lost_s": 360.0}]}
    assert costs.stretches(meta) == [(1, 1000.0), (2, 2000.0)]
    folder = tmp_path / "row"
    folder.mkdir()
    (folder / "meta.json").write_text(json.dumps(meta))
    r = costs.measured_row(str(folder), SiloParams(feed=True))
    assert r["cpu_h"] == pytest.approx(5000.0 / 3600.0) and r["threads_all"] is None and r["stretches_recorded"]
    assert r["lost_cpu_h"] == pytest.approx(360.0 / 3600.0)      # lost by the first stretch, on its one thread
    old = dict(meta, first_stretch_threads=None)
    assert costs.stretches(old) is None
    (folder / "meta.json").write_text(json.dumps(old))
    r = costs.measured_row(str(folder), SiloParams(feed=True))
    assert r["cpu_h"] == pytest.approx(2 * 3000.0 / 3600.0) and r["threads_all"] == 2 and not r["stretches_recorded"]
    assert r["lost_cpu_h"] == pytest.approx(2 * 360.0 / 3600.0)  # threads not known: the last stretch's
    for wall_s, held in ((3500.0, 0.0), (3200.0, 160.0)):           # processes that ended cleanly hold their lost work
        (folder / "meta.json").write_text(json.dumps(dict(old, wall_time_s=wall_s)))
        assert costs.measured_row(str(folder), SiloParams(feed=True))["lost_cpu_h"] == pytest.approx(2 * held / 3600.0)
    r.update(study="orifice", size="full", row="Do6mm", run="row", status="complete", params=SiloParams(feed=True))
    costs.write([r], {"speed_law": "x", "exits_constant": 1.0, "steady_rows": 1, "transient_s": 0.0,
                      "Q_over_Q_beverloo": 1.0, "fill_s_per_grain": 0.0}, str(tmp_path / "out"))
    text = (tmp_path / "out" / "README.md").read_text()
    assert "**1.9** (1.7 in their runs; 0.0 in the fills they reused, from the packings' notes; 0.20 lost" in text
    assert "| complete |  |  |  | 0.83 | 1.67 | 0.20 |  |" in text
    law = lambda n: 2.8e6 * n ** -0.25
    one = [{"status": "complete", "grains": n, "threads": 1, "grain_steps_per_s": law(n),
            "params": SiloParams()} for n in (1000, 4000, 16000)]
    two = {"status": "complete", "grains": 8000, "threads": 2, "threads_all": 2, "stretches_recorded": True,
           "resumes": 1, "grain_steps_per_s": 1.6 * law(8000), "params": SiloParams(feed=True)}
    mixed = dict(two, threads_all=None, grain_steps_per_s=1.1 * law(8000))      # one and two threads: not counted
    older = dict(two, stretches_recorded=False, grain_steps_per_s=0.9 * law(8000))   # threads not known
    model = costs.predict(one + [two, mixed, older], str(tmp_path / "cache"), {})
    assert model["two_thread_rows"] == 1 and model["two_thread_speedup"] == pytest.approx(1.6)
    # a row whose last stretch ran on one thread but an earlier on two is not one thread's: the law leaves it out
    slow = dict(mixed, threads=1, grains=2000, grain_steps_per_s=0.1 * law(2000))
    assert costs.predict(one + [slow], str(tmp_path / "cache"), {})["speed_law"] == model["speed_law"]


def test_wall_time_lost_after_a_checkpoint_is_kept_once_however_many_resumes_die(tmp_path, monkeypatch):
    """A dies 300 s past its checkpoint K; B resumes from K and dies before its first progress write; C
    resumes from K and dies 49 s into its stretch; D resumes from K.  Each resume reloads K's resume list
    (empty) and writes its own entry over the meta's: the last entry must hold all that was lost, 349 s,
    neither A's 300 s twice nor the idle time between the processes."""
    from yade_scripts.contract.runfiles import wall_time_lost, write_progress
    clock = {"t": 1000.0}
    monkeypatch.setattr(time, "time", lambda: clock["t"])
    folder = str(tmp_path)
    read = lambda: json.load(open(os.path.join(folder, schema.PROGRESS)))
    checkpoint, meta = 700.0, []                             # K written at 700 s by A, which began at 100 s

    def resume():                                            # what discharge.run_from_params does
        progress = read()
        write_progress(folder, clock["t"], time_s=0.15, iter=4, resumed=True)
        lost = wall_time_lost(progress, checkpoint, meta, 0)
        meta[:] = [{"wall_time_lost_s": lost}]               # K's reloaded list (empty) plus this entry
        return lost
    write_progress(folder, 100.0, time_s=0.2, iter=5, discharged=0.1)        # A's last record, at 1000 s
    clock["t"] = 1100.0
    lost_b = resume()                                                          # B dies at once
    clock["t"] = 1200.0
    lost_c = resume()
    clock["t"] = 1250.0
    write_progress(folder, 1201.0, time_s=0.16, iter=5, discharged=0.11)     # C's stretch, 49 s in; C dies
    clock["t"] = 1400.0
    lost_d = resume()
    assert (lost_b, lost_c, lost_d) == (300.0, 300.0, 349.0)
    assert wall_time_lost({}, checkpoint) == 0.0                              # no record: nothing known lost
    assert wall_time_lost({"wall_clock": 1000.0}, checkpoint) == 300.0        # a record of the old writer
    # a resume from a later checkpoint reloads the entries before it: those are not added again
    assert wall_time_lost({"wall_clock": 1000.0, "stretch_start": 900.0}, 950.0, [{"wall_time_lost_s": 5.0}], 1) == 50.0


def test_the_head_studys_main_series_stays_its_longest_when_the_friction_silos_heads_join():
    """head-friction.table's rows with friction.table's 1.5-Ds rows make three-head series of a larger silo; the
    head study's main series (its figures, its validation, the tall column) stays the four heads of head.table."""
    head = studies.get("head")
    params = [study_rows.row_params(r) for t in ("head.table", "head-friction.table", "friction.table")
              for r in study_rows.read_table(os.path.join(studies.TABLE_DIR, t))[1]]
    main = head.main_series(params)
    assert len(main) == 4 and {p.silo_diameter for p in main} == {0.015}
    assert len(head.series(params)) == 4
    assert studies.get("orifice").main_by == "silo"
