"""A run over several MPI ranks: the stepper's passes on owned + halo particles.

Every rank builds the whole system from the case (`solver.system.build_system`), keeps the
particles of its box (`decomposition`: recursive coordinate bisection, or slabs along one
axis) and receives, from the ranks whose boxes are near, copies of their particles within
h + skin of it (the halo). Its arrays are ordered

    [owned fluid | halo fluid | owned solid | halo solid]

so that the fluid stays [0, nf) and the solids [nf, n) as the kernels expect. The kernels run
over all local rows; a halo row's own neighbourhood is incomplete, so after each pass the
fields that pass wrote and a later pass reads at a neighbour are refreshed on the halo rows
from their owners (`DistributedBackend`). The state (x, V, ρ, P, ω) of a halo row is then
its owner's at every point of the step, and the passes that work row by row (predictor,
corrector, equation of state, surface kinematics, clearance) repeat the owner's arithmetic
on it. Reductions: Δt and the shifting's largest speed (max, exact), the fluid volume of M26
and the bodies' loads (sums over the owned particles, added in rank order, the same on every
rank). The bodies' state is on every rank and advances identically there; contact and
lubrication see a body's whole surface (`BodySurfaces`).

Halos are rebuilt and particles migrate to the box they are in (`DistributedStepper.
distribute`) when any particle has moved more than half the skin since the last rebuild and
at every re-sort (``numerics.resort_interval``); the cuts are placed again when the particle
counts drift apart by more than `REBALANCE`. Outputs and checkpoints are gathered to rank 0
and written in the particles' global order (their order when the run started, or in the
checkpoint it resumed from), so a checkpoint resumes on any number of ranks.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit, prange

from ..io.errors import CaseError, SimulationError
from ..numerics.consistent import FLAG_B, FLAG_BHAT
from ..numerics.neighbours import cell_sort_order
from ..physics import bodies as bd
from ..physics.contact import make_contact
from ..physics.fluid import eos_pressure
from ..physics.impact import make_impact_barrier
from ..physics.lubrication import make_lubrication
from ..physics.shapes import to_world
from ..solver.backend import NumbaBackend
from ..solver.integrator import Stepper, search_skin
from ..solver.scans import max_norms
from ..solver.simulation import Interrupted, Simulation
from ..solver.state import StepWork
from ..solver.system import PARTICLE_ARRAYS, ParticleSystem, build_system
from ..solver.update import VOLUME_TOL, fluid_volume
from . import decomposition as dc
from .exchange import Exchanger, HaloPlan

REBALANCE = 1.05  # largest/mean particles per rank above which the cuts move
CARRIED = (*PARTICLE_ARRAYS, "gid", "dv1")  # what a particle takes along when it migrates


class BodySurfaces:
    """The surface particles of every body, whole, on every rank: what contact and
    lubrication read of a system (``x``, ``particles_of``), placed by the bodies' pose (which
    every rank holds), so that they do not depend on which rank owns which particle."""

    def __init__(self, system: ParticleSystem):
        sol = system.solids
        sp = system.solid_particles
        body = sol.kind[system.solid[sp]] != bd.WALL
        self.solids = sol
        self.params = system.params
        self.boundary = system.boundary
        self.solid = system.solid[sp][body].copy()
        self._body_x = system.body_x[sp][body].copy()
        self._rows = {int(k): np.flatnonzero(self.solid == k) for k in np.unique(self.solid)}
        self._x = np.empty_like(self._body_x)
        self._pose = None  # the pose `_x` was placed at

    def particles_of(self, s: int) -> np.ndarray:
        return self._rows.get(int(s), np.zeros(0, np.int64))

    @property
    def x(self) -> np.ndarray:
        """World positions at the bodies' present pose (placed again only when it moved)."""
        sol = self.solids
        pose = (sol.center.tobytes(), np.asarray(sol.orientation).tobytes())
        if pose != self._pose:
            for k, rows in self._rows.items():
                self._x[rows] = to_world(self._body_x[rows], sol.center[k], sol.orientation[k])
            self._pose = pose
        return self._x


class OnSurfaces:
    """A contact or lubrication object that is given `BodySurfaces` whatever system it is
    called with."""

    def __init__(self, inner, surfaces: BodySurfaces):
        self.inner = inner
        self.surfaces = surfaces

    def __call__(self, system):
        return self.inner(self.surfaces)

    def prepare(self, system, *args):
        return self.inner.prepare(self.surfaces, *args)

    def overlaps(self, system, *args, **kwargs):
        return self.inner.overlaps(self.surfaces, *args, **kwargs)

    def __getattr__(self, name):
        return getattr(self.inner, name)


@njit(cache=True, parallel=True)
def _scale_density(nf, k, mass, rho, eos, p, vol):
    """ρ ← k ρ, then P and ω = m/ρ (the rescaling of M26 with a global k)."""
    p0, c2, rho_ref = eos
    for i in prange(nf):
        rho[i] *= k
        p[i] = eos_pressure(rho[i], p0, c2, rho_ref)
        vol[i] = mass[i] / rho[i]


class DistributedBackend(NumbaBackend):
    """`NumbaBackend`'s passes over a rank's owned and halo particles, each followed by the
    halo exchange of what it wrote (or by the reduction of what it returns)."""

    name = "numba-cpu-mpi"

    def __init__(self, system, stepper: DistributedStepper):
        super().__init__(system)
        self.st = stepper

    def _x(self, plan, *arrays) -> None:
        t0 = time.perf_counter()
        self.st.ex.exchange(plan, *arrays)
        self.st.timer.add("halo_exchange", t0)

    def correction_velocity(self, w, nl) -> None:
        super().correction_velocity(w, nl)
        self._x(self.st.plan_fluid, w.lapv)  # read at fluid neighbours by the wall pressure

    def velocity(self, w, nl) -> None:
        super().velocity(w, nl)
        self._x(self.st.plan_fluid, w.lapv)

    def wall_pressure(self, w, nl) -> None:
        super().wall_pressure(w, nl)
        self._x(self.st.plan_solid, self.sys.p, self.sys.rho)

    def pressure(self, w, nl) -> None:
        super().pressure(w, nl)
        self._x(self.st.plan, w.gradp)  # 1/ρ is the halo row's own, from its owner's ρ

    def rates(self, w, nl, stage, lo, hi, dt, modified, momentum) -> None:
        super().rates(w, nl, stage, lo, hi, dt, modified, momentum)
        plan = self.st.plan_fluid if hi <= self.sys.nf else self.st.plan
        self._x(plan, w.dv[stage], w.drho[stage])

    def correct_and_move(self, w, nrho, dt) -> float:
        return self.st.ex.max(super().correct_and_move(w, nrho, dt))

    def shift(self, w, *args) -> None:
        super().shift(w, *args)  # the halo rows' geometric sums are incomplete: send the result
        s = self.sys
        self._x(self.st.plan_fluid, s.x, s.v, s.rho, s.p, s.vol)

    def conserve_volume(self, target: float) -> float:
        s = self.sys
        local = fluid_volume(self.st.nfo, s.mass, s.rho)
        k = float(self.st.ex.sum_ordered(np.array([local]))[0]) / target
        if abs(k - 1.0) <= VOLUME_TOL:
            return 0.0
        _scale_density(s.nf, k, s.mass, s.rho, self.eos, s.p, s.vol)
        return k - 1.0

    def solid_end(self) -> int:
        return self.sys.nf + self.st.nso  # the owned solid particles: each load summed once

    def surface_traction(self, w, loads, rigid_form: bool) -> None:
        super().surface_traction(w, loads, rigid_form)
        self._sum_loads(loads)

    def ghost_forces(self, nl, loads) -> None:
        """The ghosts' reaction (M24) summed over the owned ghosts, then over ranks."""
        super().ghost_forces(nl, loads)
        self._sum_loads(loads)

    def _sum_loads(self, loads) -> None:
        """The fluid's force and torque on every solid: this rank's owned particles' sums,
        added over ranks in rank order (the same bits on every rank)."""
        parts = (loads.force_pressure, loads.force_viscous, loads.torque_pressure,
                 loads.torque_viscous)  # fmt: skip
        total = self.st.ex.sum_ordered(np.concatenate([a.ravel() for a in parts]))
        c = 0
        for a in parts:
            a.reshape(-1)[...] = total[c : c + a.size]
            c += a.size


class DistributedStepper(Stepper):
    """`Stepper` over one rank's particles: the halo rebuilt and particles migrated when
    they have moved far enough (`distribute`), the counters summed over ranks."""

    def __init__(self, system, contact, ex: Exchanger, owned: dict, kind: str = "rcb"):
        self.ex = ex
        super().__init__(system, contact, backend=lambda s: DistributedBackend(s, self))
        pr = system.params
        self.margin = search_skin(pr)  # the halo's reach beyond h
        self.reach = pr.h + self.margin
        # the boxes of the ranks (`decomposition.RCB` or `.Slabs`), placed by `distribute`
        self.dec = dc.make(kind, pr.lower, pr.upper, pr.box, ex.size, pr.h, self.reach)
        self.placed = False
        self.redistributions = 0
        self.rebalances = 0
        self.imbalance_max = 1.0
        self.imbalance_last = 1.0
        self.distribute(owned)

    # -------------------------------------------------------------- layout
    def owned_rows(self) -> np.ndarray:
        s = self.sys
        return np.concatenate([np.arange(self.nfo), s.nf + np.arange(self.nso)])

    def owned(self) -> dict:
        """The owned particles' carried arrays (`CARRIED`), fluid first."""
        s = self.sys
        rows = self.owned_rows()
        out = {k: getattr(s, k)[rows] for k in PARTICLE_ARRAYS}
        out["gid"] = self.gid[rows]
        out["dv1"] = self.work.dv[1][rows]
        return out

    def _place(self, x: np.ndarray) -> None:
        """The cuts from all ranks' particles (``x`` this rank's; collective)."""
        self.dec.place(x, self.ex.sum_ordered)
        self.placed = True
        self.rebalances += 1

    def _tally(self, dest: np.ndarray) -> tuple[np.ndarray, bool]:
        """The particles every rank will own after a migration to ``dest`` (summed over
        ranks), and whether some rank has particles for a rank that is not its partner (in
        the same reduction; collective)."""
        R, me = self.ex.size, self.ex.rank
        other = np.ones(R, bool)
        other[[me, *self.dec.partners(me)]] = False
        local = np.bincount(dest, minlength=R).astype(np.float64)
        total = self.ex.sum_ordered(np.append(local, float(other[dest].any())))
        return total[:R], bool(total[R] > 0.0)

    def distribute(self, owned: dict) -> None:
        """Migrate the ``owned`` particles (this rank's, `CARRIED` arrays) to the ranks whose
        boxes hold them, placing the cuts again where the counts have drifted apart, and
        rebuild the halos and the exchange plans (collective)."""
        ex, s = self.ex, self.sys
        R, me = ex.size, ex.rank
        if not self.placed:
            self._place(owned["x"])
        dest = self.dec.owner(owned["x"])
        counts, far = self._tally(dest)
        drift = dc.imbalance(counts)  # of the boxes as they were: what the steps ran with
        self.imbalance_max = max(self.imbalance_max, drift)
        if drift > REBALANCE:
            self._place(owned["x"])
            dest = self.dec.owner(owned["x"])
            counts, far = self._tally(dest)
        self.imbalance_last = dc.imbalance(counts)
        self.imbalance_max = max(self.imbalance_max, self.imbalance_last)
        # to the partners alone where every rank's particles all go to partners (they moved
        # less than the skin since the last rebuild, in boxes placed as they were), else to
        # every rank (the first placement; a box edge moved far)
        to = [np.flatnonzero(dest == r) for r in range(R)]
        if far:
            got = ex.alltoall_rows(owned, to)
        else:
            got = ex.neighbour_rows(owned, to, self.dec.partners(me))
        mine = {k: np.concatenate([g[k] for g in got]) for k in CARRIED}
        pr = s.params
        fl = np.flatnonzero(mine["solid"] < 0)
        so = np.flatnonzero(mine["solid"] >= 0)
        if fl.size > 1:  # each group by cell, for the caches
            fl = fl[cell_sort_order(mine["x"][fl], pr.h, pr.box)]
        if so.size > 1:
            so = so[cell_sort_order(mine["x"][so], pr.h, pr.box)]
        mine = {k: a[np.concatenate([fl, so])] for k, a in mine.items()}
        nfo, nso = fl.size, so.size
        # the halos: this rank's particles within h + skin of each neighbouring rank's box
        near = set(self.dec.partners(me))
        send = [
            np.flatnonzero(self.dec.near(mine["x"], r)) if r in near else np.zeros(0, np.int64)
            for r in range(R)
        ]
        halo = ex.neighbour_rows(mine, send, near)  # (partners: a symmetric relation)
        hf = np.array([int(np.count_nonzero(h["solid"] < 0)) for h in halo], np.int64)
        hs = np.array([h["solid"].size for h in halo], np.int64) - hf
        nf = nfo + int(hf.sum())
        local = {
            k: np.concatenate(
                [
                    mine[k][:nfo],
                    *[h[k][: hf[r]] for r, h in enumerate(halo)],
                    mine[k][nfo:],
                    *[h[k][hf[r] :] for r, h in enumerate(halo)],
                ]  # fmt: skip
            )
            for k in CARRIED
        }
        # the plans: sent rows in the new local numbering, received rows by source
        send_idx = np.concatenate(send).astype(np.int64)
        send_idx = np.where(send_idx < nfo, send_idx, send_idx - nfo + nf)
        recv = []
        of, os_ = nfo, nf + nso
        for r in range(R):
            recv.append(of + np.arange(hf[r]))
            recv.append(os_ + np.arange(hs[r]))
            of += hf[r]
            os_ += hs[r]
        recv_rows = np.concatenate(recv).astype(np.int64)
        self.plan = HaloPlan(
            send_idx, np.array([a.size for a in send], np.int64), recv_rows, hf + hs
        )
        self.plan_fluid = self.plan.subset(send_idx < nf, recv_rows < nf)
        self.plan_solid = self.plan.subset(send_idx >= nf, recv_rows >= nf)
        # the local system
        for k in PARTICLE_ARRAYS:
            setattr(s, k, np.ascontiguousarray(local[k]))
        s.nf = nf
        s.n = s.x.shape[0]
        s.sort_count += 1  # the neighbour search searches afresh
        self.nfo, self.nso = nfo, nso
        self.gid = local["gid"]
        self.work = StepWork.allocate(s.n, nf, pr.dim)
        self.work.dv[1][...] = local["dv1"]
        self.x_ref = s.x.copy()
        self.redistributions += 1

    def _moved(self) -> float:
        """The largest distance an owned particle has moved since the halos were built."""
        s = self.sys
        rows = self.owned_rows()
        d = s.x[rows] - self.x_ref[rows]
        box = s.params.box
        for a in range(d.shape[1]):
            if box[a] > 0.0:
                d[:, a] -= box[a] * np.round(d[:, a] / box[a])
        local = float(np.sqrt((d * d).sum(1).max())) if rows.size else 0.0
        return self.ex.max(local)

    def reordered(self, perm) -> None:  # pragma: no cover - a decomposed system is not resorted
        raise RuntimeError("a decomposed system is re-sorted by `distribute`")

    # ---------------------------------------------------------------- step
    def step(self, dt: float, t: float) -> None:
        t0 = time.perf_counter()
        if self.margin <= 0.0 or self._moved() > 0.5 * self.margin:
            self.distribute(self.owned())
        self.timer.add("migration", t0)
        pairs = self.pairs_total
        super().step(dt, t)
        st = self.nl.start
        s = self.sys
        owned_pairs = int(st[self.nfo] - st[0] + st[s.nf + self.nso] - st[s.nf])
        self.pairs_total = pairs + owned_pairs

    def _keep_clear(self) -> None:
        """The clearance safeguard on the owned fluid; the halo copies of what it moved
        follow by an exchange, the count is summed over ranks."""
        s = self.sys
        before = self.clearance_corrections
        nf = s.nf
        s.nf = self.nfo
        try:
            super()._keep_clear()
        finally:
            s.nf = nf
        moved = self.ex.sum_int(self.clearance_corrections - before)
        self.clearance_corrections = before + moved
        if moved:
            self.ex.exchange(self.plan_fluid, s.x, s.v)

    @property
    def singular_count(self) -> int:
        flag = self.work.flag[self.owned_rows()]
        return self.ex.sum_int(np.count_nonzero(flag & (FLAG_B | FLAG_BHAT)))


def _pick(arrays: dict, rows: np.ndarray) -> dict:
    return {k: a[rows] for k, a in arrays.items()}


class DistributedSimulation(Simulation):
    """`Simulation` over the ranks of ``comm``: rank 0 writes every output, gathered in the
    particles' global order."""

    comm = None  # set by `make_simulation`
    _gathered_state = None

    def __init__(self, resolved: dict, out_dir=None):
        super().__init__(resolved, out_dir)
        if hasattr(self, "_overlap_geometry"):  # the overlap check sees whole bodies
            self._overlap_geometry = self._checks_geometry

    def _setup(self, resolved: dict):
        ex = Exchanger(self.comm)
        g = build_system(resolved)
        self.n_global, self.nf_global = g.n, g.nf
        pr = g.params
        try:
            kind = dc.chosen_kind()
        except ValueError as exc:
            raise CaseError(str(exc)) from None
        try:
            dc.make(kind, pr.lower, pr.upper, pr.box, ex.size, pr.h,
                    pr.h + search_skin(pr)).check()  # fmt: skip
        except ValueError as exc:
            raise CaseError(f"domain: {exc}") from None
        surfaces = BodySurfaces(g)
        contact = make_contact(g)
        geo = contact if contact is not None else _contact_geometry(g)
        self._checks_geometry = None if geo is None else OnSurfaces(geo, surfaces)
        lubrication = make_lubrication(g)
        barrier = make_impact_barrier(g, contact)
        target = fluid_volume(g.nf, g.mass, g.rho)
        owned = self._global_rows(g.arrays(), np.zeros((g.n, pr.dim)), ex, pr)
        local = ParticleSystem(pr, int(np.count_nonzero(owned["solid"] < 0)),
                               _pick(owned, slice(None)), g.solids, g.boundary)  # fmt: skip
        local.contact_k = g.contact_k
        del g
        st = DistributedStepper(
            local, None if contact is None else OnSurfaces(contact, surfaces), ex, owned, kind
        )
        st.lubrication = None if lubrication is None else OnSurfaces(lubrication, surfaces)
        st.barrier = None if barrier is None else OnSurfaces(barrier, surfaces)
        st.fluid_volume = target
        self.ex = ex
        return local, st

    @staticmethod
    def _global_rows(arrays: dict, dv1: np.ndarray, ex: Exchanger, pr) -> dict:
        """This rank's share of global arrays (every rank holds them): an equal split of
        the rows, which `DistributedStepper.distribute` then moves to their boxes."""
        n = arrays["x"].shape[0]
        rows = np.array_split(np.arange(n), ex.size)[ex.rank]
        out = {k: np.ascontiguousarray(arrays[k][rows]) for k in PARTICLE_ARRAYS}
        out["gid"] = rows.astype(np.int64)
        out["dv1"] = np.ascontiguousarray(dv1[rows])
        return out

    def particle_count(self) -> int:
        return self.n_global

    # ---------------------------------------------------------- reductions
    def _max_norms(self):
        s = self.system
        vmax, amax = max_norms(s.v, s.n, self.stepper.work.dv[1], s.nf)
        return self.ex.max(vmax), self.ex.max(amax)

    def check(self) -> None:
        """`Simulation.check` on every rank; where one finds a problem every rank raises it
        (the first rank's message), so that none waits for the others."""
        try:
            super().check()
            msg = None
        except SimulationError as exc:
            msg = str(exc)
        found = [m for m in self.ex.allgather(msg) if m is not None]
        if found:
            raise SimulationError(found[0])

    # ------------------------------------------------------------- gathers
    def gather_global(self, local: dict) -> dict | None:
        """The per-particle arrays ``local`` (local rows first) of all ranks' owned particles
        on rank 0, in global order; None elsewhere."""
        st = self.stepper
        rows = st.owned_rows()
        parts = self.ex.gather((st.gid[rows], {k: np.asarray(a)[rows] for k, a in local.items()}))
        if parts is None:
            return None
        gid = np.concatenate([p[0] for p in parts])
        out = {}
        for k in local:
            vals = np.concatenate([p[1][k] for p in parts])
            a = np.empty((self.n_global,) + vals.shape[1:], vals.dtype)
            a[gid] = vals
            out[k] = a
        return out

    def gathered_snapshot(self):
        """(x, fields) of all particles on rank 0 in global order; None elsewhere."""
        s = self.system
        fields = {k: v for k, v in self.snapshot_fields().items() if np.shape(v)[:1] == (s.n,)}
        g = self.gather_global({"__x": s.x, **fields})
        if g is None:
            return None
        return g.pop("__x"), g

    def state_arrays(self) -> dict:
        """The checkpoint's arrays, the particles' gathered on rank 0 in global order
        (collective; while a checkpoint is written, the gathered ones)."""
        if self._gathered_state is not None:
            return self._gathered_state
        arr = super().state_arrays()
        particle = {k: v for k, v in arr.items() if k.startswith("p_") or k == "f_dv1"}
        g = self.gather_global(particle)
        return {**arr, **g} if g is not None else arr

    def _save_checkpoint(self, newest, *args) -> None:
        arr = self.state_arrays()  # collective
        if self.ex.rank == 0:
            self._gathered_state = arr
            try:
                super()._save_checkpoint(newest, *args)
            finally:
                self._gathered_state = None
        self.ex.comm.Barrier()

    def _resort(self) -> None:
        """Every ``numerics.resort_interval`` steps: migration and new halos (which also
        sorts each rank's particles by cell)."""
        self.stepper.distribute(self.stepper.owned())

    def _outputs(self, csv, snaps, eps_t, force_row=False) -> None:
        # a stop signal (Ctrl-C, SIGTERM) reaches the ranks at different steps: all stop
        # at the step where the first saw it
        self._stop = bool(self.ex.max(float(self._stop)))
        super()._outputs(csv, snaps, eps_t, force_row)

    def restore(self, arrays: dict, meta: dict) -> None:
        """The checkpoint's particles (global order, any number of ranks wrote it) shared
        out to the boxes, then `Simulation.restore` for the rest."""
        st = self.stepper
        pr = self.system.params
        glob = {k: arrays[f"p_{k}"] for k in PARTICLE_ARRAYS}
        st.placed = False
        st.distribute(self._global_rows(glob, arrays["f_dv1"], self.ex, pr))
        s = self.system
        local = {f"p_{k}": getattr(s, k) for k in PARTICLE_ARRAYS}
        super().restore({**arrays, **local, "f_dv1": st.work.dv[1]}, meta)

    # ------------------------------------------------------------- outputs
    def _open_outputs(self, out, resume_meta):
        csv, snaps = super()._open_outputs(out, resume_meta) if self.ex.rank == 0 else (None, None)
        return RootCSV(csv), (GatheredSnapshots(snaps, self) if self.snap_interval > 0 else None)

    def summary(self) -> dict:
        info = super().summary()
        st = self.stepper
        info["particles"] = self.n_global
        info["fluid_particles"] = self.nf_global
        info["pair_interactions_per_second"] = (
            self.ex.sum_int(st.pairs_total) * info["pair_interactions_per_second"]
            / max(st.pairs_total, 1)
        )  # fmt: skip
        steps = max(self.step_count, 1)
        info["mpi"] = {
            "ranks": self.ex.size,
            # "rcb" or "slabs", the cuts, each rank's box ([lower, upper) per axis, open
            # outwards at a non-periodic end of the domain)
            **st.dec.record(),
            "owned_particles": [int(c) for c in self.ex.allgather(st.nfo + st.nso)],
            "halo_particles": [int(c) for c in self.ex.allgather(self.system.n - st.nfo - st.nso)],
            "imbalance_last": st.imbalance_last,
            "imbalance_max": st.imbalance_max,
            "rebalances": st.rebalances,
            "redistributions": st.redistributions,
            # bytes all ranks send per step: the halo exchanges of the passes, and the
            # migrations and halo rebuilds (their arrays' bytes, without pickling's)
            "exchange_bytes_per_step": self.ex.sum_int(self.ex.bytes_sent) / steps,
            "migration_bytes_per_step": self.ex.sum_int(self.ex.bytes_moved) / steps,
            "halo_exchanges_per_step": self.ex.exchanges / steps,
            # point-to-point messages all ranks send per step, likewise (a migration to
            # every rank counts ranks - 1 per rank, one to the partners one per partner)
            "exchange_messages_per_step": self.ex.sum_int(self.ex.messages_sent) / steps,
            "migration_messages_per_step": self.ex.sum_int(self.ex.messages_moved) / steps,
            # the largest resident memory of each rank so far (the whole system while it
            # was built, and on rank 0 the gathered snapshots and checkpoints)
            "peak_memory_mb": [round(m, 1) for m in self.ex.allgather(_peak_rss_mb())],
        }
        return info

    def _abort_unless_collective(self) -> None:
        """What stops a run on every rank at once (a diagnosis, an interruption) ends it
        normally; anything else raised on one rank alone (an output that cannot be written,
        a bug) would leave the others waiting at their next exchange, so it aborts every
        rank (``MPI_Abort``) after its traceback."""
        import sys
        import traceback

        exc = sys.exc_info()[1]
        if exc is None or isinstance(exc, (SimulationError, Interrupted)):
            return
        text = traceback.format_exc() + f"rank {self.ex.rank}: aborting all {self.ex.size} ranks\n"
        sys.stderr.write(text)
        sys.stderr.flush()
        time.sleep(1.0)  # for the launcher to pass the message on before it ends the ranks
        self.ex.comm.Abort(1)

    def _write_run_json(self, session_wall: float) -> None:
        self._abort_unless_collective()  # (it runs as the run ends, an exception or not)
        if self.ex.rank == 0:
            super()._write_run_json(session_wall)
        else:
            self.summary()  # its reductions are collective


def _peak_rss_mb() -> float:
    import resource
    import sys

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB (bytes on macOS)
    return peak / (2**20 if sys.platform == "darwin" else 2**10)


def _contact_geometry(system):
    from ..physics import contact

    make = getattr(contact, "contact_geometry", None)
    return None if make is None else make(system)


class RootCSV:
    """The body history on rank 0 (every rank holds the same rows); on the other ranks a
    stand-in whose methods do nothing and whose counts (``*_written``) are 0."""

    def __init__(self, csv):
        self.csv = csv

    def __getattr__(self, name):
        csv = self.__dict__.get("csv")
        if csv is not None:
            return getattr(csv, name)
        if name.endswith("_written"):
            return 0
        return _nothing


def _nothing(*args, **kwargs) -> None:
    return None


class GatheredSnapshots:
    """A snapshot writer on every rank that gathers the particles and writes on rank 0."""

    def __init__(self, writer, sim: DistributedSimulation):
        self.writer = writer
        self.sim = sim

    def write(self, index, time, x, fields):
        g = self.sim.gathered_snapshot()
        if g is not None:
            self.writer.write(index, time, *g)

    def truncate(self, count):
        if self.writer is not None:
            self.writer.truncate(count)


def make_simulation(comm):
    """The `DistributedSimulation` class bound to ``comm``."""
    return type("DistributedSimulation", (DistributedSimulation,), {"comm": comm})
