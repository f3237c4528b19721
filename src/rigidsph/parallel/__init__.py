"""Runs over several MPI ranks: domain decomposition, halo exchange, gathered outputs.

``mpiexec -n N rigidsph run CASE`` runs one case over N ranks (docs/architecture.md,
"Parallel runs (MPI)"). A process started without a launcher, or by one with one rank, never
imports mpi4py and runs the single-process code unchanged; `world` says which it is.

* `decomposition`: recursive coordinate bisection (the default) or slabs along one axis,
  weighted by particle count (``RIGIDSPH_DECOMPOSITION``), ownership, halo selection;
* `exchange`: the halo plans and their exchange (messages to the partner ranks alone),
  migration, reductions;
* `distributed`: `DistributedBackend`, `DistributedStepper`, `DistributedSimulation`;
* `root`: what only rank 0 does (the run folder, plots, reports) and its result broadcast.
"""

from __future__ import annotations

import os

# the variables a launcher sets to the number of ranks (MPICH/Hydra and Slurm's PMI,
# Open MPI, PMIx)
_SIZE_VARIABLES = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE")

_WORLD: list = []  # the communicator once looked up (None: a single process)


def launched_ranks() -> int:
    """The number of ranks the launcher says this process is one of (1 without one)."""
    for var in _SIZE_VARIABLES:
        v = os.environ.get(var)
        if v and v.strip().isdigit():
            return int(v)
    return 1


def world():
    """``MPI.COMM_WORLD`` where this process is one of several MPI ranks, else None (one
    process, or no launcher: mpi4py is then not imported)."""
    if _WORLD:
        return _WORLD[0]
    comm = None
    if launched_ranks() > 1:
        try:
            from mpi4py import MPI
        except ImportError as exc:
            raise RuntimeError(
                f"this process is one of {launched_ranks()} MPI ranks but mpi4py is not "
                'installed: pip install "rigidsph[mpi]"'
            ) from exc
        if MPI.COMM_WORLD.Get_size() > 1:
            comm = MPI.COMM_WORLD
    _WORLD.append(comm)
    return comm


def rank() -> int:
    """This process's rank (0 for a single process)."""
    comm = world()
    return 0 if comm is None else comm.Get_rank()


def is_root() -> bool:
    return rank() == 0


def threads_per_rank() -> int | None:
    """The Numba threads a rank takes where the run does not say (``--threads``,
    ``NUMBA_NUM_THREADS``): the node's cores shared among the ranks on that node, so that
    ranks do not oversubscribe it. None for a single process (its default is unchanged)."""
    comm = world()
    if comm is None or os.environ.get("NUMBA_NUM_THREADS"):
        return None
    from mpi4py import MPI

    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    local = node.Get_size()
    node.Free()
    import numba

    return max(1, min(int(numba.config.NUMBA_NUM_THREADS), (os.cpu_count() or 1) // local))
