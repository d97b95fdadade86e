"""Fill, settle and discharge a flat-bottom silo; write its run folder under results/.

Run headless by YADE::

    yade -n -j 1 -x yade_scripts/silo_run.py [name=value ...] [results_dir=results/runs]

``name=value`` sets any field of ``SiloParams`` (SI units, e.g. ``orifice_diameter=6e-3``).
Under ``yade-batch`` the same script reads its row through YADE's table idiom
(``readParamsFromTable``), so a single run and a study row share one parameter object.

Run options (not physics): ``mpi=1`` (under mpiexec: the discharge on yade.mpy, see
yade_scripts/parallel/mpi_run.py), ``results_dir`` (default results/runs), ``cache_dir`` (default
``<results_dir>/../cache``, where packings are kept), ``timing=1`` (YADE's per-engine
timing into meta.json), ``fill_only=1`` (build the cached packing and stop), ``resume=0``
(discard a run folder's checkpoint and start afresh; by default an unfinished run with a
checkpoint continues from it).

The files of a run folder are those of ``yade_scripts/contract/schema.py``; a run is
``complete`` only when it reached its stop criterion.  Exit status: 0 done, 2 bad
parameters, a refused checkpoint or a folder that holds another run, 3 stopped by the stability guard, 4 interrupted by
SIGTERM (a checkpoint was written: run the same command again to resume).
"""
import json
import os
import signal
import sys
import warnings

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0] if sys.argv and sys.argv[0].endswith(".py")
                                                             else __file__)))
try:                                 # PYTHONPATH holds the repository under make and the drivers
    import yade_scripts              # noqa: F401
except ImportError:
    sys.path.insert(0, REPO_ROOT)

from yade.wrapper import Omega  # noqa: E402

from yade_scripts.contract import ParameterError, SiloParams  # noqa: E402
from yade_scripts.contract.identity import IdentityMismatch  # noqa: E402
from yade_scripts.contract.words import split_words  # noqa: E402
from yade_scripts.measure.guard import SimulationUnstable  # noqa: E402
from yade_scripts.sim.checkpoint import CheckpointMismatch  # noqa: E402
from yade_scripts.sim.loop import Interrupt  # noqa: E402
from yade_scripts.sim.run_folder import print_result, run_from_params  # noqa: E402
from yade_scripts.sim.packing import FILL_STOP, FillInterrupted, load_or_build_packing  # noqa: E402
from yade_scripts.parallel.launch import ranks_launched  # noqa: E402
from yade_scripts.command_words import default_options, params_from_words, read_command_line  # noqa: E402

O = Omega()
OPTIONS = default_options(REPO_ROOT)     # the run options and their defaults (yade_scripts/command_words.py)
INTERRUPT = Interrupt()                  # the signal the run reads (set by _terminate)


def _table_row(values: dict, options: dict) -> tuple:
    """A yade-batch job (table:line): its row, read by YADE, overrides the words' values and options."""
    from yade.utils import readParamsFromTable
    defaults = dict(SiloParams().to_dict(), **values, **options)
    readParamsFromTable(noTableOk=True, **{k: (json.dumps(v) if isinstance(v, (list, tuple)) else v)
                                           for k, v in defaults.items()})
    from yade.params import table      # created by readParamsFromTable
    values = {}
    for k in SiloParams().to_dict():
        v = getattr(table, k)
        values[k] = json.loads(v) if isinstance(v, str) and v.startswith("[") else v
    for k in options:
        if getattr(table, k, ""):
            options[k] = getattr(table, k)
    return values, options


def _batch_row():
    """``_table_row`` under yade-batch, else None."""
    return _table_row if os.environ.get("YADE_BATCH") or os.environ.get("PARAM_TABLE") else None


def params_from_command_line(argv: list) -> tuple:
    """``name=value`` words -> (SiloParams, options); a yade-batch row overrides both."""
    return params_from_words(argv, OPTIONS, _batch_row())


def _terminate(signum, frame):
    """SIGTERM (a batch queue's time limit), or SIGUSR1 (what ``mpiexec`` forwards to every rank; SIGTERM to it
    kills them): the fill or the discharge checkpoints at its next check and stops."""
    INTERRUPT.signum = FILL_STOP["signal"] = signum


def main(argv: list) -> int:
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGUSR1, _terminate)
    got = read_command_line(argv, OPTIONS, _batch_row())     # a bad word: one line [params] error: ..., exit 2
    if got is None:
        return 2
    p, options = got
    mpi = str(options["mpi"]) == "1"
    if mpi or ranks_launched() > 1:
        if not mpi:
            print(f"[params] error: started on {ranks_launched()} MPI ranks without mpi=1: each rank would run the "
                  "whole discharge; add mpi=1 (yade.mpy domain decomposition) or run one process", file=sys.stderr,
                  flush=True)
            return 2
        from yade_scripts.parallel import mpi_run
        try:
            mpi_run.refuse_unsupported(p)
        except ParameterError as exc:
            print(f"[params] error: {exc}", file=sys.stderr, flush=True)
            return 2
        if mpi_run.mp.rank > 0:          # a worker: steps its subdomain at the master's command, writes nothing
            if str(options["fill_only"]) != "1":
                mpi_run.main(p, options)
            return 0
    print(f"[params] run {p.name}: Ds = {p.silo_diameter * 1e3:g} mm, Do = {p.orifice_diameter * 1e3:g} mm "
          f"({p.orifice_shape}), z0 = {p.fill_height * 1e3:g} mm, dt = {p.timestep:.3e} s "
          f"({p.timestep_fraction:g} t_R), threads = {O.numThreads}", flush=True)
    try:
        if str(options["fill_only"]) == "1":
            path, cached = load_or_build_packing(p, options["cache_dir"])
            print(f"[fill] packing {'reused' if cached else 'built'}: {path}", flush=True)
            return 0
        if mpi:
            out_dir, meta = mpi_run.main(p, options, INTERRUPT)
        elif str(options["clear_contacts"]) == "1":     # the serial reference of the exact MPI comparison
            from yade_scripts.parallel.reference import SerialRun
            SerialRun.clear_contacts = True
            out_dir, meta = run_from_params(p, options, run_class=SerialRun, interrupt=INTERRUPT)
        else:
            out_dir, meta = run_from_params(p, options, interrupt=INTERRUPT)
    except FillInterrupted as exc:
        print(f"[fill] interrupted: {exc}; run the same command again to resume", file=sys.stderr, flush=True)
        return 4
    except SimulationUnstable as exc:
        print(f"[guard] run stopped: {exc}", file=sys.stderr, flush=True)
        return 3
    except CheckpointMismatch as exc:
        print(f"[resume] error: {exc}", file=sys.stderr, flush=True)
        return 2
    except IdentityMismatch as exc:
        print(f"[run] refused: {exc}", file=sys.stderr, flush=True)
        return 2
    except ParameterError as exc:
        print(f"[params] error: {exc}", file=sys.stderr, flush=True)
        return 2
    print_result(meta, out_dir)
    return 4 if meta["status"] == "interrupted" else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
