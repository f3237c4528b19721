"""Running a case from the outside: ``run_case(case, out_dir)`` from t = 0 into a run folder,
``resume_run(out_dir)`` from its checkpoint (the same ``bodies.csv`` byte for byte as an
uninterrupted run), the run folder's rules (io.runfolder), the report printed at the end, the
plots, and ``load_history`` for a finished run. The time loop itself is
:class:`rigidsph.solver.simulation.Simulation`.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..io.checkpoint import DAMAGED_SUFFIX, load_latest
from ..io.errors import SimulationError
from ..parallel import is_root, threads_per_rank
from ..parallel.root import on_root, simulation_class
from . import threadpool
from .simulation import CHECKPOINT, Interrupted, Simulation


def run_case(
    case,
    out_dir,
    threads: int | None = None,
    quiet: bool = False,
    stop_after_steps: int | None = None,
    progress_every: float | None = None,
    overwrite: bool = False,
    resume_if_exists: bool = False,
) -> dict:
    """Run a Case from t = 0 into ``out_dir``; returns the run summary (also in run.json).

    ``out_dir`` must be empty or new (else :class:`~rigidsph.io.runfolder.RunFolderError`)
    unless ``overwrite`` (it is cleared first) or ``resume_if_exists`` (the run continues from
    its checkpoint where it has one, as :func:`resume_run`, else starts afresh); only a folder
    holding a rigidsph run is ever cleared. The resolved case is written as ``case.toml``.

    The case's validation warnings (``case.warnings``) are emitted as
    :class:`~rigidsph.io.errors.CaseWarning` and recorded in run.json (``"warnings"``)."""
    from ..io.runfolder import prepare_run_folder, write_case_toml

    out_dir = Path(out_dir)
    quiet = quiet or not is_root()  # over several MPI ranks rank 0 reports
    resume = on_root(
        prepare_run_folder, out_dir, overwrite=overwrite, resume_if_exists=resume_if_exists
    )
    case_warnings = emit_case_warnings(case)
    if resume:
        if not quiet:
            print(f"{out_dir} holds a checkpoint: continuing that run")
        return resume_run(
            out_dir,
            threads=threads,
            quiet=quiet,
            stop_after_steps=stop_after_steps,
            progress_every=progress_every,
            expect=case,
        )
    _threads(threads)
    sim = simulation_class()(case.resolved, out_dir)
    sim.warnings = case_warnings
    sim.adjusted = case.adjusted
    on_root(write_case_toml, out_dir, case.resolved, case.source)
    try:
        info = sim.run(
            quiet=quiet, stop_after_steps=stop_after_steps, progress_every=progress_every
        )
    except Interrupted:
        if not quiet:
            print(
                f"interrupted at t = {sim.t:.6g} s; checkpoint written — continue with "
                f"`rigidsph resume {out_dir}`"
            )
        raise
    _report(sim, info, quiet)
    if case.resolved["output"].get("plot", True):
        on_root(_plots, out_dir, quiet)
    return info


def resume_run(
    out_dir,
    threads: int | None = None,
    quiet: bool = False,
    overrides: dict | None = None,
    stop_after_steps: int | None = None,
    progress_every: float | None = None,
    expect=None,
) -> dict:
    """Continue the run in ``out_dir`` from its checkpoint (optionally with a new time.end).

    The newest readable checkpoint is used: a damaged one (truncated, not HDF5, failing its
    checksum) is renamed ``<name>.damaged``, said on stderr and recorded in run.json
    (``checkpoint_fallbacks``), and the one before it is used; where none can be read a
    :class:`~rigidsph.io.checkpoint.CheckpointError` names each file and what is wrong.

    ``expect`` (a Case; ``run_case(..., resume_if_exists=True)``, a requeued job) must be the
    checkpoint's case but for the keys ``overrides`` may change, which it then sets.

    The contact keys (``contact.range``, ``contact.distance``, ``contact.stiffness``) may also
    change, but only where the contact force is exactly zero at the checkpoint under both the
    old and the new settings, so that the continued run is what the new settings would have
    given from there (for a run whose gaps only shrink, such as a disk settling onto a wall,
    from the start). Each such change is recorded in run.json under ``resumed_with``.
    """
    from ..io.case import Case
    from ..io.runfolder import write_case_toml

    quiet = quiet or not is_root()
    _threads(threads)
    out_dir = Path(out_dir)
    try:
        arrays, meta, used, damaged = on_root(load_latest, out_dir / CHECKPOINT)
    except FileNotFoundError:
        raise SimulationError(
            f"no checkpoint in {out_dir} ({CHECKPOINT} missing): nothing to resume"
        ) from None
    fallback = on_root(_set_aside, damaged, used, meta) if damaged else None
    resolved = meta["case"]
    contact_keys = {"contact.range", "contact.distance", "contact.stiffness"}
    allowed = {"time.end"} | contact_keys
    if expect is not None:
        overrides = {
            **_differences(expect.resolved, resolved, out_dir, allowed),
            **(overrides or {}),
        }
    changed_contact = {}
    if overrides:
        bad = set(overrides) - allowed
        if bad:
            from ..io.errors import CaseError

            raise CaseError(f"resume can only change {sorted(allowed)}, not {sorted(bad)}")
        changed_contact = {k: v for k, v in overrides.items() if k in contact_keys}
        resolved = (
            Case.from_dict(resolved, name=resolved["case"]["name"])
            .with_overrides(overrides)
            .resolved
        )
    sim = simulation_class()(resolved, out_dir)
    sim.restore(arrays, meta)
    if fallback is not None:
        sim.checkpoint_fallbacks.append(fallback)
    on_root(write_case_toml, out_dir, resolved)
    if changed_contact:
        values = {k: resolved["contact"][k.split(".")[1]] for k in changed_contact}
        f_new = sim.stepper.contact(sim.system)[0] if sim.stepper.contact else np.zeros(1)
        if np.any(arrays["f_fc"] != 0.0) or np.any(f_new != 0.0):
            from ..io.errors import CaseError

            raise CaseError(
                f"resume cannot set {values}: the contact force is not zero at the checkpoint "
                f"(t = {meta['t']:g} s) under the old or the new settings, so the run so far is "
                "not what the new settings would have given; valid: contact settings under which "
                "no contact acts at the checkpoint, or a fresh run"
            )
        sim.resumed_with.append({"time": float(meta["t"]), "set": values})
    info = sim.run(
        quiet=quiet,
        resume_meta=meta,
        stop_after_steps=stop_after_steps,
        progress_every=progress_every,
    )
    _report(sim, info, quiet)
    if resolved["output"].get("plot", True):
        on_root(_plots, out_dir, quiet)
    return info


def _set_aside(damaged: list, used: Path, meta: dict) -> dict:
    """Rename each damaged checkpoint ``<name>.damaged`` (so that the next save keeps the one
    used), say so on stderr and return the record for run.json's ``checkpoint_fallbacks``."""
    import sys

    record = {"time": float(meta["t"]), "used": used.name, "damaged": []}
    for path, message in damaged:
        aside = path.with_name(path.name + DAMAGED_SUFFIX)
        os.replace(path, aside)
        print(f"warning: {message}; it is kept as {aside.name}", file=sys.stderr)
        record["damaged"].append({"file": path.name, "problem": message, "kept_as": aside.name})
    print(
        f"warning: resuming from an earlier checkpoint, {used.name} (t = {meta['t']:.6g} s)",
        file=sys.stderr,
    )
    return record


def _differences(new: dict, old: dict, out_dir: Path, allowed: set) -> dict:
    """The keys of resolved case ``new`` whose values differ from ``old``'s (the checkpoint's),
    as overrides; a RunFolderError unless all are in ``allowed``. Keys the checkpoint's case
    lacks (resolved by an older version, which keeps their legacy values) are not compared."""
    from ..io.errors import format_value
    from ..io.runfolder import RunFolderError

    found: dict = {}
    was: dict = {}

    def walk(a, b, path):
        if isinstance(a, dict) and isinstance(b, dict):
            for k in a:
                if k in b:
                    walk(a[k], b[k], f"{path}.{k}" if path else k)
        elif (
            isinstance(a, list)
            and isinstance(b, list)
            and len(a) == len(b)
            and all(isinstance(x, dict) for x in a + b)
        ):
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                walk(x, y, f"{path}.{i}")
        elif a != b:
            found[path], was[path] = a, b

    walk(new, old, "")
    other = sorted(set(found) - allowed)
    if other:
        listed = ", ".join(
            f"{k} = {format_value(found[k])} (the run's: {format_value(was[k])})" for k in other
        )
        raise RunFolderError(
            f"{out_dir} holds a run of another case ({listed}): --resume-if-exists continues "
            f"only the same case (it may change {', '.join(sorted(allowed))}); --overwrite "
            "starts afresh"
        )
    return found


def emit_case_warnings(case) -> list[str]:
    """Emit each of ``case.warnings`` as a :class:`~rigidsph.io.errors.CaseWarning`
    (attributed to the first caller outside rigidsph); returns them as a list."""
    import sys
    import warnings

    from ..io.errors import CaseWarning

    messages = [str(w) for w in getattr(case, "warnings", []) or []]
    package = str(Path(__file__).resolve().parents[1])
    frame, level = sys._getframe(0), 1
    while frame is not None and str(Path(frame.f_code.co_filename).resolve()).startswith(package):
        frame, level = frame.f_back, level + 1
    for message in messages if is_root() else ():  # over several MPI ranks: once
        warnings.warn(message, CaseWarning, stacklevel=level)
    return messages


def _threads(threads):
    """Set up Numba's threads for a run (solver.threadpool.start: the OpenMP layer first,
    the wait policy, the number of threads); a no-op for what is already configured."""
    if threads is None:  # over several MPI ranks: the node's cores shared among its ranks
        threads = threads_per_rank()
    threadpool.start(threads=None if threads is None else int(threads))


def _report(sim: Simulation, info: dict, quiet: bool) -> None:
    if quiet:
        return
    ph = info["phase_seconds"]
    tot = sum(ph.values()) or 1.0
    print(
        f"done: t = {info['time']:.6g} s in {info['steps']} steps, {info['particles']} "
        f"particles, wall {info['wall_time_s']:.1f} s, "
        f"{info['particle_steps_per_second']:.3g} particle-steps/s"
    )
    wait = info.get("thread_wait") or {}
    changes = info.get("thread_changes") or []
    if wait:
        print(
            f"  threads: {info.get('threads')}, idle threads {wait['wait']} ({wait['reason']})"
            + (f"; {len(changes)} thread change(s), in run.json" if changes else "")
        )
    print(
        "  time per phase: "
        + ", ".join(
            f"{k} {100 * v / tot:.0f} %" for k, v in sorted(ph.items(), key=lambda kv: -kv[1])
        )
    )


def _plots(out_dir: Path, quiet: bool) -> None:
    try:
        from ..io.plots import plot_run

        figures = plot_run(out_dir)  # written to out_dir/plots/
        if not quiet and figures:
            print("  plots: " + ", ".join(str(out_dir / "plots" / f) for f in figures))
    except Exception as exc:  # plotting must never lose a finished run
        print(f"warning: plotting failed: {exc}")


def load_history(out_dir) -> dict:
    """Body histories of a finished run: {body name: {column: array}} (bodies.h5 where the
    run wrote it, else bodies.csv: io.output.read_body_history)."""
    from ..io.output import read_body_history

    return read_body_history(out_dir)


__all__ = ["run_case", "resume_run", "load_history", "Interrupted"]
