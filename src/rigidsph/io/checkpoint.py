"""Checkpoints: a flat set of NumPy arrays plus JSON metadata in one HDF5 file.

``save_checkpoint(path, arrays, meta)`` writes to a temporary file in the same folder and moves it
over ``path`` with :func:`os.replace`, so a checkpoint on disk is always complete (a crash leaves
the previous one). Arrays are stored uncompressed with their dtype and shape and come back bit for
bit; ``meta`` (any JSON-serialisable dict, NumPy scalars allowed) is stored as a JSON string
attribute, so e.g. a NumPy generator state ``rng.bit_generator.state`` (a dict with 128-bit ints)
round-trips exactly. Array names may contain ``/`` (stored as HDF5 groups).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from rigidsph.io.output import dumps_json

FORMAT = "rigidsph-checkpoint"
VERSION = 1


def save_checkpoint(path: str | os.PathLike, arrays: dict[str, np.ndarray], meta: dict) -> Path:
    """Write ``arrays`` and ``meta`` to ``path`` atomically; returns the path."""
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta_text = dumps_json(meta, indent=None)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["version"] = VERSION
            f.attrs["meta"] = meta_text
            for name, value in arrays.items():
                arr = np.asarray(value)
                if arr.dtype.kind in "OUS":
                    raise TypeError(f"checkpoint array {name!r} has unsupported dtype {arr.dtype}")
                f.create_dataset(name, data=arr)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise
    return path


def load_checkpoint(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict]:
    """Return ``(arrays, meta)`` as saved by :func:`save_checkpoint`."""
    import h5py

    arrays: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != FORMAT:
            raise ValueError(f"{path}: not a rigidsph checkpoint")
        meta_text = f.attrs["meta"]
        if isinstance(meta_text, bytes):
            meta_text = meta_text.decode("utf-8")
        meta = json.loads(meta_text)

        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                arrays[name] = np.array(obj[()])

        f.visititems(visit)
    return arrays, meta
