"""Halo plans and the collective operations of a decomposed run (mpi4py).

A `HaloPlan` lists, for every other rank, the owned rows this rank sends it (``send_idx``,
grouped by destination) and the halo rows that receive what every rank sends here
(``recv_rows``, grouped by source, in the order that source packed them). `exchange` packs the
named arrays' rows side by side into one float64 buffer and moves it with one ``Alltoallv``,
so that after it every halo row holds its owner's values. Reductions that feed the state
(body loads, the fluid volume) are gathered and summed in rank order, hence the same on
every rank and from run to run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class HaloPlan:
    send_idx: np.ndarray  # (S,) int64: rows sent, grouped by destination rank
    send_counts: np.ndarray  # (R,) rows sent to each rank
    recv_rows: np.ndarray  # (Q,) int64: rows received, grouped by source rank
    recv_counts: np.ndarray  # (R,) rows received from each rank

    def subset(self, keep_send: np.ndarray, keep_recv: np.ndarray) -> HaloPlan:
        """The plan restricted to the sent rows where ``keep_send`` and the received rows
        where ``keep_recv`` (both sides must select the same rows, as a filter by particle
        kind does)."""
        R = self.send_counts.size
        sd = np.repeat(np.arange(R), self.send_counts)
        rs = np.repeat(np.arange(R), self.recv_counts)
        return HaloPlan(
            self.send_idx[keep_send],
            np.bincount(sd[keep_send], minlength=R).astype(np.int64),
            self.recv_rows[keep_recv],
            np.bincount(rs[keep_recv], minlength=R).astype(np.int64),
        )

    @property
    def rows(self) -> int:
        return int(self.send_idx.size)


def _displs(counts: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)


class Exchanger:
    """The collective operations of one communicator; counts the bytes each rank sends."""

    def __init__(self, comm):
        from mpi4py import MPI

        self.comm = comm
        self.MPI = MPI
        self.size = comm.Get_size()
        self.rank = comm.Get_rank()
        self.bytes_sent = 0  # by the halo exchanges of the passes, since the start
        self.bytes_moved = 0  # by migrations and halo rebuilds (`alltoall_rows`)
        self.exchanges = 0

    # ------------------------------------------------------------------ halos
    def exchange(self, plan: HaloPlan, *arrays: np.ndarray) -> None:
        """Every halo row of ``plan`` of each array (float64, rows first) takes its owner's
        values, in one message per pair of ranks."""
        widths = [int(np.prod(a.shape[1:], dtype=np.int64)) for a in arrays]
        cols = sum(widths)
        send = np.empty((plan.send_idx.size, cols))
        c = 0
        for a, wd in zip(arrays, widths, strict=True):
            send[:, c : c + wd] = a.reshape(a.shape[0], -1)[plan.send_idx]
            c += wd
        recv = np.empty((plan.recv_rows.size, cols))
        dt = self.MPI.DOUBLE
        self.comm.Alltoallv(
            [send, plan.send_counts * cols, _displs(plan.send_counts) * cols, dt],
            [recv, plan.recv_counts * cols, _displs(plan.recv_counts) * cols, dt],
        )
        c = 0
        for a, wd in zip(arrays, widths, strict=True):
            a.reshape(a.shape[0], -1)[plan.recv_rows] = recv[:, c : c + wd]
            c += wd
        self.bytes_sent += send.nbytes
        self.exchanges += 1

    def alltoall_rows(self, arrays: dict, dest_idx: list) -> list:
        """Send the rows ``dest_idx[r]`` of every array of ``arrays`` to rank r; returns, per
        source rank, the dict of the rows it sent here (pickled messages: for the occasional
        migration and halo rebuild, not for every pass)."""
        out = [{k: np.ascontiguousarray(a[idx]) for k, a in arrays.items()} for idx in dest_idx]
        got = self.comm.alltoall(out)
        self.bytes_moved += sum(
            a.nbytes for r, d in enumerate(out) if r != self.rank for a in d.values()
        )
        return got

    # ------------------------------------------------------------- reductions
    def max(self, value: float) -> float:
        return float(self.comm.allreduce(float(value), op=self.MPI.MAX))

    def sum_int(self, value: int) -> int:
        return int(self.comm.allreduce(int(value), op=self.MPI.SUM))

    def sum_ordered(self, local: np.ndarray) -> np.ndarray:
        """Σ over ranks of ``local`` (float64), added in rank order: the same bits on every
        rank and in every run with this many ranks."""
        a = np.ascontiguousarray(local, dtype=np.float64)
        parts = np.empty((self.size,) + a.shape)
        self.comm.Allgather(a, parts)
        total = parts[0].copy()
        for r in range(1, self.size):
            total += parts[r]
        return total

    def allgather(self, obj) -> list:
        return self.comm.allgather(obj)

    def gather(self, obj) -> list | None:
        return self.comm.gather(obj, root=0)

    def bcast(self, obj):
        return self.comm.bcast(obj, root=0)
