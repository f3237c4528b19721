"""What rank 0 alone does in a run over several ranks (the run folder, case.toml, plots,
the checkpoint it resumes from), its result broadcast to the others; and the simulation class
a run uses. Without MPI (or on one rank) each function is the plain call."""

from __future__ import annotations

from . import world


def on_root(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` on rank 0, its result (or its exception) on every rank."""
    comm = world()
    if comm is None:
        return fn(*args, **kwargs)
    result = None
    if comm.Get_rank() == 0:
        try:
            result = (True, fn(*args, **kwargs))
        except Exception as exc:  # raised on every rank below
            result = (False, exc)
    ok, value = comm.bcast(result, root=0)
    if not ok:
        raise value
    return value


def simulation_class():
    """`solver.simulation.Simulation`, or over several MPI ranks its distributed form
    (parallel.distributed)."""
    comm = world()
    if comm is None:
        from ..solver.simulation import Simulation

        return Simulation
    from .distributed import make_simulation

    return make_simulation(comm)
