"""Halo plans and the collective operations of a decomposed run (mpi4py).

A `HaloPlan` lists, for every other rank, the owned rows this rank sends it (``send_idx``,
grouped by destination) and the halo rows that receive what every rank sends here
(``recv_rows``, grouped by source, in the order that source packed them). `exchange` packs the
named arrays' rows side by side into one float64 buffer and sends each partner its part, one
nonblocking message per rank that has rows for it (``Isend``/``Irecv``, ``Waitall``): a rank
talks to the few ranks whose boxes are near, however many ranks there are. Every received
part lands at its source's place in the buffer (grouped by source rank), so after it every
halo row holds its owner's values, bit for bit what one ``Alltoallv`` would give. Migrations
and halo rebuilds (`alltoall_rows`) go to the partners alone where every destination is one
(`neighbour_rows`), else to all ranks. Reductions that feed the state (body loads, the fluid
volume) are gathered and summed in rank order, hence the same on every rank and from run to
run.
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

    def __post_init__(self):
        # the messages of an exchange: (rank, first row, rows) for each rank with rows
        self.sends = _messages(self.send_counts)
        self.recvs = _messages(self.recv_counts)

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


def _messages(counts: np.ndarray) -> list[tuple[int, int, int]]:
    """(rank, first row, rows) of each rank with a nonzero count, in rank order."""
    first = _displs(counts)
    return [(int(r), int(first[r]), int(counts[r])) for r in np.flatnonzero(counts)]


TAG_HALO = 23  # the messages of `Exchanger.exchange`
TAG_ROWS = 24  # those of `Exchanger.neighbour_rows`


class Exchanger:
    """The collective operations of one communicator; counts the bytes each rank sends."""

    def __init__(self, comm):
        from mpi4py import MPI

        self.comm = comm
        self.MPI = MPI
        self.size = comm.Get_size()
        self.rank = comm.Get_rank()
        self.bytes_sent = 0  # by the halo exchanges of the passes, since the start
        self.bytes_moved = 0  # by migrations and halo rebuilds (`alltoall_rows`, `neighbour_rows`)
        self.exchanges = 0
        self.messages_sent = 0  # messages of the halo exchanges
        self.messages_moved = 0  # messages of the migrations and halo rebuilds

    # ------------------------------------------------------------------ halos
    def exchange(self, plan: HaloPlan, *arrays: np.ndarray) -> None:
        """Every halo row of ``plan`` of each array (float64, rows first) takes its owner's
        values: one message to each rank that has rows of this one in its halo, one from
        each rank this one has rows of, nothing to or from the others."""
        widths = [int(np.prod(a.shape[1:], dtype=np.int64)) for a in arrays]
        cols = sum(widths)
        send = np.empty((plan.send_idx.size, cols))
        c = 0
        for a, wd in zip(arrays, widths, strict=True):
            send[:, c : c + wd] = a.reshape(a.shape[0], -1)[plan.send_idx]
            c += wd
        recv = np.empty((plan.recv_rows.size, cols))
        dt, comm, me = self.MPI.DOUBLE, self.comm, self.rank
        reqs = [comm.Irecv([recv[i : i + n], dt], source=r, tag=TAG_HALO) for r, i, n in plan.recvs]
        reqs += [comm.Isend([send[i : i + n], dt], dest=r, tag=TAG_HALO) for r, i, n in plan.sends]
        self.messages_sent += sum(r != me for r, _, _ in plan.sends)
        self.MPI.Request.Waitall(reqs)
        c = 0
        for a, wd in zip(arrays, widths, strict=True):
            a.reshape(a.shape[0], -1)[plan.recv_rows] = recv[:, c : c + wd]
            c += wd
        self.bytes_sent += send.nbytes
        self.exchanges += 1

    def alltoall_rows(self, arrays: dict, dest_idx: list) -> list:
        """Send the rows ``dest_idx[r]`` of every array of ``arrays`` to rank r; returns, per
        source rank, the dict of the rows it sent here (pickled messages to every rank: for
        a migration that may go anywhere, not for every pass)."""
        out = [{k: np.ascontiguousarray(a[idx]) for k, a in arrays.items()} for idx in dest_idx]
        got = self.comm.alltoall(out)
        self.bytes_moved += sum(
            a.nbytes for r, d in enumerate(out) if r != self.rank for a in d.values()
        )
        self.messages_moved += self.size - 1
        return got

    def neighbour_rows(self, arrays: dict, dest_idx: list, partners: list[int]) -> list:
        """`alltoall_rows` where only ``partners`` (a symmetric relation: this rank is one
        of each partner's) send here and ``dest_idx`` names rows for partners alone: one
        pickled message to and one from each partner, empty ones included; the parts from
        the other ranks are empty. The same result as `alltoall_rows`."""
        comm, me = self.comm, self.rank
        peers = sorted({int(q) for q in partners} - {me})
        if any(len(dest_idx[q]) for q in set(range(self.size)) - {me, *peers}):
            raise ValueError("rows for a rank that is not a partner")
        out = {q: {k: np.ascontiguousarray(a[dest_idx[q]]) for k, a in arrays.items()}
               for q in (me, *peers)}  # fmt: skip
        reqs = [comm.isend(out[q], dest=q, tag=TAG_ROWS) for q in peers]
        empty = {k: a[:0] for k, a in out[me].items()}
        got = [empty] * self.size
        got[me] = out[me]
        for q in peers:
            got[q] = comm.recv(source=q, tag=TAG_ROWS)
        self.MPI.Request.Waitall(reqs)
        self.bytes_moved += sum(a.nbytes for q in peers for a in out[q].values())
        self.messages_moved += len(peers)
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
