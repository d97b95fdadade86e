"""The discharge on YADE's MPI domain decomposition, ``yade.mpy`` (YADE's Python, every rank).

Launched as ``mpiexec -n N yade -n -x yade_scripts/silo_run.py mpi=1 [name=value ...]``: every
rank runs the same script with the same ``SiloParams``.  What each rank does:

* rank 0, the master, does everything the serial run does up to the plug: it fills or loads the
  packing, builds the holed base, re-seats the grains and opens the plug (``DischargeRun``'s own
  code, serial), and it alone writes the run folder, in the serial run's schema plus
  ``meta["mpi"]``.  It keeps the facets (side wall, base).
* ranks 1..N-1, the workers, each own the grains of one slab along the silo's axis (equal grain
  counts at the split); mpy moves grains between them as they flow (``REALLOCATE_FREQUENCY``).

Every sample interval all ranks step (``mpy.mpirun``); the scene is never merged during the
discharge.  At each sample the master asks the workers, in rank order, for what it needs
(``mpi_sample``): the grains whose side of the orifice plane changed and those below the removal
plane (the master keeps the crossing and removal ledgers, in the serial order), the guard's
positions and the grain count, then, after the removals are erased on every rank, each recorder's
part over the grains and contacts a worker owns, which the master reduces into the row
(``sim.recorders``: the same recorders as a serial run).  The facet forces are the workers'
partials (``ACCUMULATE_FORCES = False``: gathering them every step costs 9x,
``mpi_probe/README.md``), summed as parts.  A worker waits for the master's command by polling
with a sleep, so a waiting rank leaves its core to the others (the master's fill is serial).

What the serial scene needs under mpy (found in ``mpi_probe/``): walls whose collision mask has
bit 0 (mpy's subdomain bodies carry mask 1; the project's walls 0b110 are set to 0b111 here, the
wall-wall pairs stay excluded by the collider's ``avoidSelfInteractionMask`` 0b100); the plug
erased before the split (a plain erase; ``mpy.bodyErase`` needs a split scene); grains removed
by ``mpy.bodyErase`` on every rank.

Steady flow (``feed``): the master places the removed grains with the serial code, asking the
workers for the column's free heights at its candidate positions (the same positions and random
draws as a serial run from the same grains), and every rank that holds one of them moves it there
before the sample's parts (its owner keeps it until mpy reallocates it).

Checkpoints (``checkpoint_interval``): at each one the scene is merged onto the master, saved and
reloaded there by the serial checkpointer, and split afresh at the next interval; a resumed run
(the same command, the same number of ranks) splits the same saved scene, so it goes on as the
uninterrupted run does.  Under ``mpiexec`` the graceful stop is SIGUSR1 to ``mpiexec`` (it forwards
it to every rank; SIGTERM to ``mpiexec`` kills the ranks within seconds): the run stops at its next
scheduled checkpoint.

Not supported under mpy, each refused with its reason: the surcharge's lid, YADE's dissipation
accumulators (``contact_dissipation``: per-rank sums count a pair split between two ranks
twice) and VTK output.
"""
from __future__ import annotations

import sys
import time
import traceback

import numpy as np
from yade import mpy as mp
from yade.minieigenHP import Vector3
from yade.wrapper import Facet, PyRunner, Sphere

from ..contract import ParameterError, schema
from ..measure import feed
from ..sim.discharge import DischargeRun
from ..measure.resolution import contact_part
from ..sim import probes
from ..sim.recorders import FileRecorder, Sample
from ..sim.run_folder import run_from_params
from . import mpi_sample
from .reference import ClearedStart

O = mp.O        # mpy's own Omega wrapper: its flags (splitted, splittedOnce, splittedEngines) live on it
#: the walls' collision mask under mpy (bit 0 so that mpy's subdomain bodies see them)
WALL_MASK = 0b111
#: how many collider runs between two reallocations of grains to subdomains
REALLOCATE_FREQUENCY = 1
#: a waiting rank's polling period [s]
POLL_S = 0.002
_TAG = 7701


def refuse_unsupported(p) -> None:
    """Raise ParameterError for a parameter set this run mode cannot run, naming value and reason."""
    if mp.numThreads < 2:
        raise ParameterError(f"mpi=1 needs at least 2 MPI ranks (a master and a worker), got {mp.numThreads}: "
                             "launch with mpiexec -n 3 yade -n -x yade_scripts/silo_run.py mpi=1 ...")
    why = []
    if p.contact_dissipation:
        why.append("contact_dissipation = true (YADE's accumulators are per rank and count a pair split between "
                   "two ranks twice)")
    if p.surcharge:
        why.append(f"surcharge_pressure = {p.surcharge_pressure:g} Pa (the lid is one body on the master; its "
                   "contacts with the workers' grains are not summed onto it)")
    if p.vtk_interval > 0:
        why.append(f"vtk_interval = {p.vtk_interval:g} s (VTKRecorder would write the master's facets only)")
    if why:
        raise ParameterError("not supported under MPI (mpi=1): " + "; ".join(why))


# ---------------------------------------------------------------------------- master -> workers
def command(obj=None):
    """The master's command to every worker: sent by rank 0, returned on every rank.

    The workers poll for it with a sleep instead of blocking in MPI (OpenMPI's blocking
    receive spins and would take the core from the master's serial work).
    """
    comm = mp.comm
    if mp.rank == 0:
        for r in range(1, mp.numThreads):
            comm.send(obj, dest=r, tag=_TAG)
        return obj
    while not comm.Iprobe(source=0, tag=_TAG):
        time.sleep(POLL_S)
    return comm.recv(source=0, tag=_TAG)


def _owned_grains() -> list:
    """Ids of the grains this worker owns (its mirrors of other ranks' grains excluded)."""
    return [b.id for b in O.bodies if b is not None and b.subdomain == mp.rank and isinstance(b.shape, Sphere)]


def reply(obj) -> None:
    """A worker's answer to the master's last command (``ask``)."""
    mp.comm.send(obj, dest=0, tag=_TAG + 1)


def ask(cmd) -> list:
    """The master's command to every worker and their answers, by rank (polled, so the master's wait
    leaves its core to the workers); a worker's error is raised here, with its traceback."""
    command(cmd)
    comm, out = mp.comm, []
    for r in range(1, mp.numThreads):
        while not comm.Iprobe(source=r, tag=_TAG + 1):
            time.sleep(POLL_S / 4)
        out.append(comm.recv(source=r, tag=_TAG + 1))
    for r, a in enumerate(out, start=1):
        if isinstance(a, dict) and "error" in a:
            raise RuntimeError(f"MPI worker {r} failed in '{cmd['op']}':\n{a['error']}")
    return out


#: the per-step count of ``count_every_step`` (set on the master before each interval)
COUNT = {"expected": None, "steps": 0, "bad": []}


def count_step() -> None:
    """Every rank, every step (a PyRunner): the workers' owned grains against the master's list.

    Each worker sends (number, sum, sum of squares) of the ids it owns; a lost grain changes the
    number, a duplicated one too, and an exchanged id the sums.
    """
    if mp.rank == 0:
        mine = np.zeros(3)
    else:
        ids = np.asarray(_owned_grains(), dtype=float)
        mine = np.array([len(ids), ids.sum(), (ids * ids).sum()])
    total = np.zeros(3) if mp.rank == 0 else None
    mp.comm.Reduce(mine, total, op=mp.MPI.SUM, root=0)
    if mp.rank == 0 and COUNT["expected"] is not None:
        COUNT["steps"] += 1
        if not np.array_equal(total, COUNT["expected"]):
            COUNT["bad"].append((int(O.iter), int(total[0]), int(COUNT["expected"][0])))


#: wall time of each phase on this rank [s] (the master's include its waits for the workers)
PHASES = {"steps": 0.0, "events": 0.0, "heights": 0.0, "parts": 0.0, "erase": 0.0}


def steps(n: int) -> None:
    t0 = time.time()
    mp.mpirun(n)
    PHASES["steps"] += time.time() - t0


def engine_times() -> dict:
    """This rank's YADE engine times since the split [s] (``timing=1``; mpy's PyRunners by label)."""
    out = {}
    for e in getattr(O, "splittedEngines", None) or O.engines:
        k = e.label or type(e).__name__
        out[k] = out.get(k, 0.0) + e.execTime * 1e-9
    return out


#: the master's state towards the workers: stopped (the last command sent) and inside an interval's
#: collectives (from its command to the end of the steps: an error there leaves the workers inside
#: mpy's collectives, where only MPI_Abort reaches them)
LINK = {"stopped": False, "in_interval": False}


def stop_all(timing: bool) -> list | None:
    """The master's last command; with ``timing`` every rank's engine times and phases come back (a list by rank)."""
    LINK["stopped"] = True
    command({"op": "stop"})
    mine = {"engines": engine_times() if timing else {}, "phases": dict(PHASES)}
    return mp.comm.gather(mine, root=0)


def move_everywhere(moves) -> None:
    """Steady flow: each grain put back (id, x, y, z) at rest there, on every rank that holds it.

    Its owner keeps it until mpy reallocates it (``REALLOCATE_FREQUENCY``); its contacts are
    erased first, as the serial put-back does, and the jump past its bound's sweep makes the
    next step run the collision detection on every rank (NewtonIntegrator's displacement check).
    Its height at this sample (``State.refPos``, ``mpi_sample``) is where it now is.
    """
    t0 = time.time()
    zero = Vector3(0, 0, 0)
    for i, x, y, z in moves:
        if i >= len(O.bodies) or O.bodies[i] is None:
            continue
        for inter in O.interactions.withBody(i):      # its real contacts, as the serial put-back
            O.interactions.erase(inter.id1, inter.id2)
        st = O.bodies[i].state
        st.pos, st.vel, st.angVel = Vector3(x, y, z), zero, zero
        st.refPos = st.pos
    PHASES["erase"] += time.time() - t0


def unsplit() -> None:
    """The master, after a merge: the scene without what mpy's split added (its subdomain bodies and their
    bound functor), as the first split found it."""
    for b in O.bodies:
        if b is not None and b.isSubdomain:
            O.bodies.erase(b.id)
    collider = mp.typedEngine("InsertionSortCollider")
    collider.boundDispatcher.functors = [f for f in collider.boundDispatcher.functors
                                         if type(f).__name__ != "Bo1_Subdomain_Aabb"]


def resplit() -> None:
    """Every rank, after a checkpoint: the next ``mpirun`` splits the master's scene as the first one did."""
    O.splitted = False
    O.splittedOnce = False
    mp._REALLOC_COUNT = 0
    mp.bodiesToImport = []


def erase_everywhere(ids) -> None:
    t0 = time.time()
    mp.bodyErase(ids)
    PHASES["erase"] += time.time() - t0


def _joined(parts, k: int, width: int, dtype=float) -> np.ndarray:
    """Element ``k`` of each worker's tuple, joined along the first axis."""
    arrs = [np.asarray(q[k], dtype=dtype).reshape((-1,) + ((width,) if width else ())) for q in parts]
    return np.concatenate(arrs) if arrs else np.zeros((0,) + ((width,) if width else ()), dtype)


class _Reduced:
    """The master's sample for the recorders' rows: the time and the grains inside (no scene)."""

    __slots__ = ("t", "n_in", "probe")

    def __init__(self, t: float, n_in: int):
        self.t, self.n_in, self.probe = t, n_in, None


# ---------------------------------------------------------------------------- the master's run
class MpiDischargeRun(ClearedStart, DischargeRun):
    """``DischargeRun`` on the master rank, its grains on the workers: sampled there, reduced here."""

    count_every_step = False
    #: ``mpi_verify=1``: every sample also merged and sampled serially, and the two compared (``_verify``)
    verify = False
    #: the largest relative difference ``_verify`` accepts between a reduced sum and the serial one
    VERIFY_TOL = 1e-9
    OVERLAP_FROM_FORCE = True        # sample 0 (before the split) and the workers: as the serial reference

    def __init__(self, p, out_dir: str, packing: str, timing: bool = False):
        super().__init__(p, out_dir, packing, timing=timing)
        self.pending_moves: list[tuple] = []   # steady flow: grains put back by this sample (id, x, y, z)
        self.facets: list[int] = []
        self.split = False
        self.mpi = {"ranks": mp.numThreads, "workers": mp.numThreads - 1, "library": "yade.mpy",
                    "decomposition": "slabs along z, equal grain counts at the split; grains reallocated "
                                     f"between subdomains every {REALLOCATE_FREQUENCY} collider run(s)",
                    "sampling": "each worker's part over the grains it owns and the contacts it counts, "
                                "reduced on the master in rank order; no scene merge",
                    "facet_forces": "workers' partial forces, summed as parts at each sample",
                    "wall_mask": WALL_MASK, "merges": 0, "interval_wall_time_s": 0.0,
                    "sample_wall_time_s": 0.0, "steps_counted": 0, "count_violations": []}
        for b in O.bodies:
            if isinstance(b.shape, Facet):
                b.mask = WALL_MASK

    MODE = "mpi"
    CODE = ("yade_scripts/parallel/*.py",)      # a change to the MPI mode refuses its checkpoints, not the serial ones
    STATE = DischargeRun.STATE + ("mpi", "facets")

    def checkpoint_info(self) -> dict:
        return {"mode": self.MODE, "ranks": mp.numThreads}

    def checkpoint(self, checkpointer, reason: str = "interval") -> None:
        """The scene merged onto the master (every rank), saved and reloaded there as a serial run's; the
        next interval splits the reloaded scene afresh (mpy's first split, from the grains' saved
        subdomains), as a resumed run does from the same file.

        So a run that goes on after a checkpoint and a run resumed from it start their split from the
        same bytes.  Before the save the master drops what the split added (the subdomain bodies, their
        bound functor), so that the next split finds the scene as the first one did."""
        c0 = time.time()
        command({"op": "merge"})
        mp.mergeScene()
        self.mpi["checkpoint_merges"] = self.mpi.get("checkpoint_merges", 0) + 1
        unsplit()
        m0 = time.time()
        super().checkpoint(checkpointer, reason)
        command({"op": "resplit"})
        resplit()
        PHASES["checkpoint"] = PHASES.get("checkpoint", 0.0) + time.time() - c0
        PHASES["checkpoint_merge"] = PHASES.get("checkpoint_merge", 0.0) + m0 - c0

    @classmethod
    def resume(cls, p, out_dir, checkpointer, cur, timing=False):
        """The run as it stood at the checkpoint; its next interval splits the loaded scene.  The same
        number of ranks as the checkpoint's, so that the split is the same."""
        if cur.get("mode") == cls.MODE and cur.get("ranks") != mp.numThreads:
            raise ParameterError(f"{out_dir} holds a checkpoint of an MPI run on {cur.get('ranks')} ranks and this run "
                                 f"has {mp.numThreads}: launch it with mpiexec -n {cur.get('ranks')} (the same ranks "
                                 "give the same decomposition), or pass resume=0 to start afresh")
        self = super().resume(p, out_dir, checkpointer, cur, timing=timing)
        self.pending_moves, self.split = [], False
        self._configure_workers()
        return self

    def open_plug(self) -> None:
        """The serial start (sample 0 on the intact scene), then the grains' subdomains for the split.

        Each grain's height at this sample goes into its ``State.refPos`` (``mpi_sample``)."""
        super().open_plug()
        self.facets = [b.id for b in O.bodies if isinstance(b.shape, Facet)]
        pos = np.array([tuple(O.bodies[i].state.pos) for i in self.ids])
        workers = mp.numThreads - 1
        edges = np.quantile(pos[:, 2], np.linspace(0.0, 1.0, workers + 1))
        slab = np.clip(np.searchsorted(edges, pos[:, 2], side="right") - 1, 0, workers - 1)
        for i, k in zip(self.ids, slab):
            b = O.bodies[i]
            b.subdomain = int(k) + 1
            b.state.refPos = b.state.pos
        for i in self.facets:
            O.bodies[i].subdomain = 0
        if self.count_every_step:     # a PyRunner on every rank (it travels with the scene to the workers)
            O.engines = O.engines + [PyRunner(iterPeriod=1, command="import yade_scripts.parallel.mpi_run as m; m.count_step()",
                                              label="mpiCount")]
        self.mpi["split_z_edges_m"] = [float(e) for e in edges]
        self.mpi["grains_per_worker_at_split"] = np.bincount(slab, minlength=workers).tolist()
        self._configure_workers()

    def _configure_workers(self) -> None:
        """What the workers sample with: the facets, the bands, the time step, the guard's orifice."""
        geo = self.geo
        command({"op": "config", "cfg": {
            "geo": {k: getattr(geo, k) for k in ("side_ids", "side_normals", "side_band", "band_edges",
                                                 "base_ids", "plug_ids")},
            "plane_of": dict(geo.plane_of), "dt": self.resolution.dt, "halfspan": self._guard_halfspan(),
            "overlap_from_force": self.OVERLAP_FROM_FORCE}})

    def _step(self) -> None:
        self._clear_once()
        LINK["in_interval"] = True
        command({"op": "step", "chunk": self.chunk})
        w0 = time.time()
        ids = np.asarray(self.ids, dtype=float)
        COUNT["expected"] = np.array([len(ids), ids.sum(), (ids * ids).sum()])
        steps(self.chunk)
        self.split = True
        LINK["in_interval"] = False
        self.mpi["steps_counted"] = COUNT["steps"]
        if COUNT["bad"]:
            self.mpi["count_violations"] = COUNT["bad"][:20]
            raise RuntimeError(f"MPI subdomains lost or duplicated grains: (step, owned, expected) = {COUNT['bad'][:5]}")
        self.mpi["interval_wall_time_s"] += time.time() - w0

    def _move_grain(self, i: int, xyz) -> None:
        """Steady flow: moved on every rank that holds it, before the sample's parts."""
        self.pending_moves.append((int(i), float(xyz[0]), float(xyz[1]), float(xyz[2])))

    def _free_heights(self, xy) -> np.ndarray:
        t0 = time.time()
        out = np.max(np.vstack(ask({"op": "heights", "xy": np.asarray(xy, float), "radius": self.p.grain_radius})),
                     axis=0)
        PHASES["heights"] += time.time() - t0
        return out

    def sample(self, t: float) -> None:
        """``DischargeRun.sample`` over the workers' grains: the same ledgers, in the same order, and the
        recorders' rows from the reduced parts (sample 0, before the split, is the serial one)."""
        if not self.split:
            return super().sample(t)
        p, w0 = self.p, time.time()
        ev = ask({"op": "events"})
        PHASES["events"] += time.time() - w0
        count = tuple(sum(e["count"][j] for e in ev) for j in range(3))
        expected = (len(self.ids), sum(self.ids), sum(i * i for i in self.ids))
        if count != expected:
            raise RuntimeError(f"MPI subdomains lost or duplicated grains at t = {t:.4f} s: the workers own {count[0]} "
                               f"grains (id sum {count[1]}, sum of squares {count[2]}), the run expects {expected[0]} "
                               f"({expected[1]}, {expected[2]})")
        self._guard_positions(t, np.vstack([np.asarray(e["extremes"], float).reshape(-1, 3) for e in ev]))
        ch = [e["changed"] for e in ev]
        ids = _joined(ch, 0, 0, np.int64)
        o = np.argsort(ids, kind="stable")
        self.plane.record_changed(t, t - self.last_t, ids[o], _joined(ch, 1, 3)[o], _joined(ch, 2, 3)[o],
                                  _joined(ch, 3, 3)[o], _joined(ch, 4, 0)[o])
        self.last_t = t
        gn = [e["gone"] for e in ev]
        gone = _joined(gn, 0, 0, np.int64)
        o = np.argsort(gone, kind="stable")
        gone = [int(i) for i in gone[o]]
        erase = []
        if gone:
            self.removals.record(t, _joined(gn, 1, 3)[o], _joined(gn, 2, 3)[o], _joined(gn, 3, 3)[o])
            self.plane.forget(gone)
            if p.feed:
                new = feed.place(self.rng, np.zeros((0, 3)), len(gone), heights=self._free_heights, **self._feed_room())
                for i, xyz in zip(gone, new):
                    self._reinsert(t, i, xyz)
            else:
                erase = gone
                out = set(gone)
                self.ids = [i for i in self.ids if i not in out]
        if self.plane.net_out > self.last_exit[1]:
            self.last_exit = (t, self.plane.net_out)
        files = [r for r in self.recorders if isinstance(r, FileRecorder)]
        wants = {r.wants(self, t) for r in files} - {None}
        want = "all" if "all" in wants else ("slab" if wants else None)
        w1 = time.time()
        if erase:
            erase_everywhere(erase)
        answers = ask({"op": "parts", "t": t, "erase": erase, "move": self.pending_moves, "want": want})
        PHASES["parts"] += time.time() - w1
        self.pending_moves = []
        self.resolution.add_parts([a["resolution"] for a in answers])
        self._count_exchange([a["exchange"] for a in answers])
        rows = [r for r in self.recorders if not isinstance(r, FileRecorder)]
        totals = [rec.reduce([a["parts"][k] for a in answers]) for k, rec in enumerate(rows)]
        n_in = int(sum(a["n_in"] for a in answers))
        s, row = _Reduced(t, n_in), {}
        for rec, total in zip(rows, totals):
            row.update(rec.row(self, s, total))
        if want:
            g = [a["grains"] for a in answers]
            gid = _joined(g, 0, 0, np.int64)
            o = np.argsort(gid, kind="stable")
            pos, vel = _joined(g, 1, 3)[o], _joined(g, 2, 3)[o]
            gs = Sample(t, [int(i) for i in gid[o]], pos, vel, np.zeros_like(pos), pos[:, 2] > 0.0, None, None)
            gs.n_in = n_in
            for rec in files:
                if rec.wants(self, t):
                    rec.collect(self, gs)
        if self.verify:
            self._verify(t, rows, totals, answers, reinserted=self.insertions[len(self.insertions) - (len(gone) if p.feed else 0):])
        if not self.rows:
            schema.TIMESERIES.check_row(row, p)
        self._guard(t, None, row)
        self.rows.append(row)
        self.mpi["sample_wall_time_s"] += time.time() - w0

    def _count_exchange(self, by_rank) -> None:
        """Per worker, summed over samples: grains owned, mirrors held, state bytes sent per step (their
        means are ``meta["mpi"]["decomposition_mean_by_worker"]``)."""
        acc = self.mpi.setdefault("exchange_sums", {"samples": 0, "by_worker": [{} for _ in by_rank]})
        acc["samples"] += 1
        for mine, new in zip(acc["by_worker"], by_rank):
            for k, v in new.items():
                mine[k] = mine.get(k, 0) + v

    def _verify(self, t, rows, totals, answers, reinserted) -> None:
        """``mpi_verify=1``: merge the scene and compare the reduced parts with the serial parts of it.

        Counts and the extremes of per-contact Python arithmetic must be equal, sums and the resolution's
        extremes (numpy's vectorised arithmetic) within ``VERIFY_TOL`` of their scale; the grains put
        back at this sample must sit where ``feed.place`` puts them over the merged column.  The facet
        forces are not compared (the master's copies of the facets hold no force); the next interval
        splits the scene again, as every interval did before the workers sampled.  Raises on a difference;
        the largest differences go to ``meta["mpi"]["verify"]``.
        """
        command({"op": "merge"})
        mp.mergeScene()                 # a collective: every rank
        self.mpi["merges"] += 1
        ids = self.ids
        pos, vel, ang = probes.grain_state(ids)
        inside = pos[:, 2] > 0.0
        share = {i: (1.0 if ins else 0.0) for i, ins in zip(ids, inside.tolist())}
        c = probes.contact_energies(share, self.geo.plane_of if self.p.log_pressure else None,
                                    index={i: k for k, i in enumerate(ids)}, vel=vel, overlap_from_force=True)
        r = c.pop("resolution")
        m = self.p.grain_mass
        s = Sample(t, ids, pos, vel, ang, inside, c, probes)
        bad, worst = [], self.mpi.setdefault("verify", {"samples": 0, "largest_relative_difference": {}})
        worst["samples"] += 1

        def same(name, a, b, exact):
            a, b = np.asarray(a, float), np.asarray(b, float)
            if exact:
                if not np.array_equal(a, b):
                    bad.append(f"{name}: {a.tolist()} against {b.tolist()} serially")
                return
            scale = max(float(np.max(np.abs(b))) if b.size else 0.0, 1e-300)
            d = float(np.max(np.abs(a - b))) / scale if b.size else 0.0
            worst["largest_relative_difference"][name] = max(worst["largest_relative_difference"].get(name, 0.0), d)
            if not d <= self.VERIFY_TOL:
                bad.append(f"{name}: relative difference {d:.2e} (allowed {self.VERIFY_TOL:g})")
        for rec, total in zip(rows, totals):
            for k, v in rec.part(self, s).items():
                if k in ("band_force", "base_fz", "wall_fz"):
                    continue
                exact = isinstance(v, (int, np.integer)) or k in rec.MAXIMA or k.endswith("_contacts") \
                    or k.endswith("_doubles")
                if isinstance(v, tuple):
                    for j, (x, y) in enumerate(zip(total[k], v)):
                        same(f"{type(rec).__name__}.{k}[{j}]", x, y, False)
                else:
                    same(f"{type(rec).__name__}.{k}", total[k], v, exact)
        whole = contact_part(r["delta"], r["kno"], r["vn"], np.where(r["wall"], m, 0.5 * m), r["wall"], self.resolution.dt)
        parts = [a["resolution"] for a in answers]
        same("resolution.seen", sum(q["seen"] for q in parts), whole["seen"], True)
        same("resolution.under", sum(q["under"] for q in parts), whole["under"], True)
        # the extremes of numpy's vectorised per-contact arithmetic may differ in the last bit between two array
        # layouts (measured: one ulp of a speed): within the sums' tolerance
        same("resolution.max_overlap", max(q["max_overlap"] for q in parts), whole["max_overlap"], False)
        for kind in ("grain_grain", "grain_wall"):
            same(f"resolution.min_steps.{kind}", min(q["min_steps"][kind] for q in parts), whole["min_steps"][kind], False)
            same(f"resolution.max_speed.{kind}", max(q["max_speed"][kind] for q in parts), whole["max_speed"][kind], False)
        if reinserted:
            new = {row["grain_id"] for row in reinserted}
            col = pos[inside & np.array([i not in new for i in ids], bool)]
            room = self._feed_room()
            placed = np.zeros((0, 3))
            for row in reinserted:
                x, y, z = row["x_m"], row["y_m"], row["z_m"]
                want = max(feed.free_height(x, y, col, room["radius"]), feed.free_height(x, y, placed, room["radius"])) \
                    + room["gap"]
                same("put-back height", z, want, True)
                placed = np.vstack([placed, (x, y, z)])
            worst["put_backs_checked"] = worst.get("put_backs_checked", 0) + len(reinserted)
        if bad:
            raise RuntimeError(f"mpi_verify at t = {t:.4f} s: the workers' parts differ from the merged scene's: "
                               + "; ".join(bad[:8]))

    def loop_ended(self) -> None:
        """The serial bookkeeping, then the workers' last command (their times come back)."""
        super().loop_ended()
        if not LINK["in_interval"]:      # else the workers sit in mpy's collectives: main() aborts the job
            by_rank = stop_all(self.timing)
            self.mpi["phase_wall_time_s_by_rank"] = [r["phases"] for r in by_rank]
            if self.timing:
                self.mpi["engine_time_s_by_rank"] = [r["engines"] for r in by_rank]

    def write(self, status: str, meta: dict) -> None:
        self.mpi["master_phase_wall_time_s"] = dict(PHASES)
        acc = self.mpi.get("exchange_sums")
        if acc and acc["samples"]:
            self.mpi["decomposition_mean_by_worker"] = [{k: v / acc["samples"] for k, v in w.items()}
                                                        for w in acc["by_worker"]]
        meta["mpi"] = self.mpi
        super().write(status, meta)


# ---------------------------------------------------------------------------- entry
def stop_all_worker() -> None:
    mp.comm.gather({"engines": engine_times() if mp.YADE_TIMING else {}, "phases": dict(PHASES)}, root=0)


def worker_loop(p) -> int:
    """A worker: step and answer the master's questions about its grains until it says stop."""
    while True:
        cmd = command()
        op = cmd["op"]
        if op == "stop":
            stop_all_worker()
            return 0
        if op == "config":
            mpi_sample.configure(p, cmd["cfg"])
        elif op == "step":
            steps(cmd["chunk"])
        elif op == "merge":             # a checkpoint, or mpi_verify: the master holds the whole scene
            mp.mergeScene()
        elif op == "resplit":
            resplit()
        elif op == "events":
            t0 = time.time()
            reply(mpi_sample.answer(mpi_sample.events))
            PHASES["events"] += time.time() - t0
        elif op == "heights":
            t0 = time.time()
            reply(mpi_sample.answer(mpi_sample.heights, cmd["xy"], cmd["radius"]))
            PHASES["heights"] += time.time() - t0
        elif op == "parts":
            if cmd["erase"]:
                erase_everywhere(cmd["erase"])
            if cmd["move"]:
                move_everywhere(cmd["move"])
            t0 = time.time()
            reply(mpi_sample.answer(mpi_sample.parts, cmd["t"], cmd["want"]))
            PHASES["parts"] += time.time() - t0
        else:
            raise RuntimeError(f"unknown command from the master: {op!r}")


def main(p, options: dict, interrupt=None):
    """Rank 0: the run (returns run_from_params' (out_dir, meta)); a worker: its loop (returns None)."""
    mp.ACCUMULATE_FORCES = False            # every rank: the facet forces are reduced at samples instead
    mp.REALLOCATE_FREQUENCY = REALLOCATE_FREQUENCY
    if str(options.get("timing", "0")).lower() in ("1", "true", "yes"):
        mp.YADE_TIMING = True              # mpirun sets O.timingEnabled from it on every rank ...
        mp.MAX_RANK_OUTPUT = -mp.numThreads - 1   # ... and prints YADE's tables unless no rank qualifies
    if mp.rank > 0:
        try:
            worker_loop(p)
        except BaseException:       # the master would wait for this rank forever: end the whole job
            traceback.print_exc()
            print(f"[mpi] worker {mp.rank} failed: aborting every rank", flush=True)
            mp.comm.Abort(1)
        return None
    MpiDischargeRun.count_every_step = str(options.get("mpi_count_every_step", "0")) == "1"
    MpiDischargeRun.verify = str(options.get("mpi_verify", "0")) == "1"
    MpiDischargeRun.clear_contacts = str(options.get("clear_contacts", "0")) == "1"
    if MpiDischargeRun.clear_contacts and p.checkpoint_interval > 0:
        stop_all(False)
        raise ParameterError(f"clear_contacts=1 with checkpoint_interval = {p.checkpoint_interval:g} s: the reference "
                             "mode clears the contacts once, which a resumed run would do again; use one or the other")
    try:
        return run_from_params(p, options, run_class=MpiDischargeRun, interrupt=interrupt)
    except BaseException:
        if LINK["in_interval"]:         # the run folder is written (failed); the workers cannot be reached
            traceback.print_exc()
            print("[mpi] the master failed inside an interval: aborting every rank", flush=True)
            sys.stdout.flush()
            mp.comm.Abort(1)
        elif not LINK["stopped"]:       # the workers wait for a command
            stop_all(False)
        raise
