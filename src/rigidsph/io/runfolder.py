"""Run folders: what a new run may write into, and the resolved case written beside run.json.

A run starts only in an empty (or new) folder. A folder that holds anything is refused with a
:class:`RunFolderError` unless the run is told what to do with it: ``overwrite`` clears it first,
``resume_if_exists`` continues from its checkpoint where it has one and clears it otherwise (a
requeued batch job runs the same command again). Only a folder that holds a rigidsph run is ever
cleared (:data:`RUN_FILES`), so a mistyped ``--out`` cannot empty a folder of other files.

``case.toml`` is the resolved case (every key, defaults filled in) written with ``tomli_w``;
``Case.from_toml`` reads it back to the same resolved case (``None``, "does not apply", is left
out, which ``Case`` reads as "not given").
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

CASE_FILE = "case.toml"
# files and folders that only a rigidsph run writes: a folder holding one is a run folder
RUN_FILES = ("run.json", CASE_FILE, "bodies.csv", "bodies.h5", "checkpoint.h5", "snapshots")


class RunFolderError(Exception):
    """A run folder that a run may not use as it is (the command line exits with status 2)."""


def is_run_folder(path: str | os.PathLike) -> bool:
    """Whether ``path`` holds a rigidsph run (one of :data:`RUN_FILES` or an older checkpoint)."""
    from rigidsph.io.checkpoint import NEWEST, checkpoints

    p = Path(path)
    return any((p / name).exists() for name in RUN_FILES) or bool(checkpoints(p / NEWEST))


def prepare_run_folder(
    path: str | os.PathLike, overwrite: bool = False, resume_if_exists: bool = False
) -> bool:
    """Make ``path`` ready for a run; True where the run should resume from its checkpoint.

    An absent or empty folder is used as it is. A non-empty one raises :class:`RunFolderError`
    unless ``overwrite`` (the folder is cleared) or ``resume_if_exists`` (True where it holds a
    checkpoint, else it is cleared); it is cleared only where it holds a rigidsph run.
    """
    from rigidsph.io.checkpoint import NEWEST, checkpoints

    if overwrite and resume_if_exists:
        raise RunFolderError("--overwrite and --resume-if-exists exclude each other: choose one")
    p = Path(path)
    if not p.exists():
        return False
    if not p.is_dir():
        raise RunFolderError(f"{p} is a file, not a run folder: choose another output folder")
    entries = list(p.iterdir())
    if not entries:
        return False
    if resume_if_exists and checkpoints(p / NEWEST):
        return True
    if not (overwrite or resume_if_exists):
        raise RunFolderError(
            f"{p} is not empty (it holds an earlier run): --overwrite clears it and starts "
            "again, --resume-if-exists continues from its checkpoint (in Python: "
            "overwrite=True, resume_if_exists=True); or choose another output folder"
        )
    if not is_run_folder(p):
        raise RunFolderError(
            f"{p} is not empty and holds no rigidsph run (none of {', '.join(RUN_FILES)}): "
            "it is not cleared; choose another output folder"
        )
    for e in entries:
        if e.is_dir() and not e.is_symlink():
            shutil.rmtree(e)
        else:
            e.unlink()
    return False


def _without_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_without_none(v) for v in value]
    return value


def _completed(resolved: dict) -> dict:
    """``resolved`` with every key of its (table) sections: a case resolved before a key
    existed (an old checkpoint's) gets the value it runs with (``stored_value``: the key's
    legacy value, else its default), so that the file reads back to the same run."""
    import copy

    from rigidsph.io.schema import SECTIONS, stored_value

    out = copy.deepcopy(resolved)
    for name, sec in SECTIONS.items():
        table = out.get(name)
        if sec.array or not isinstance(table, dict):
            continue
        for key in sec.keys:
            if key.name not in table:
                try:
                    table[key.name] = stored_value(resolved, name, key.name)
                except KeyError:  # a default that depends on the case: left to Case
                    pass
    return out


def case_toml(resolved: dict, source: str | os.PathLike | None = None) -> str:
    """The resolved case as TOML text (``tomli_w``), headed by a comment saying what it is."""
    import tomli_w

    from rigidsph import __version__

    origin = f" from {source}" if source else ""
    head = (
        "# The resolved case of this run: every key, the defaults filled in and any value the\n"
        f"# validation adjusted (written by rigidsph {__version__}{origin}).\n"
        "# `rigidsph run case.toml --out OTHER_FOLDER` runs it again.\n"
    )
    return head + tomli_w.dumps(_without_none(_completed(resolved)))


def write_case_toml(
    folder: str | os.PathLike, resolved: dict, source: str | os.PathLike | None = None
) -> Path:
    """Write ``folder/case.toml`` (atomically); returns its path."""
    from rigidsph.io.output import _atomic_write_text

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / CASE_FILE
    _atomic_write_text(path, case_toml(resolved, source))
    return path
