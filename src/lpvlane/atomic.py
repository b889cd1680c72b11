"""Atomic file output shared by every layer: a reader never sees a half-written artefact.

Every writer goes through :func:`atomic_write`: the content is written to a temporary file in
the destination folder, given ordinary permissions (``mkstemp`` creates 0600; artefacts are
meant to be shared) and moved into place with ``os.replace`` (atomic on one file system).

A worker process may install a *write guard* (:func:`set_write_guard`): a callable checked
right before every ``os.replace``; :mod:`lpvlane.procs` uses it so that a worker whose parent
died never puts a file in place. The content hashes (:func:`sha256_file`, :func:`sha256_obj`)
are what artefacts use to name each other (see :mod:`lpvlane.outdir`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


#: Suffix of the temporary files of :func:`atomic_write` (``.<name>.<random>.tmp``); a killed
#: write leaves one behind, which :func:`lpvlane.outdir.clean_stale_tmp` removes.
TMP_SUFFIX = ".tmp"

_write_guard: Callable[[], bool] | None = None


def set_write_guard(guard: Callable[[], bool] | None) -> None:
    """Install (or remove with None) a check run before every atomic rename in this process.

    When ``guard()`` is false the write is abandoned with :class:`lpvlane.errors.OutputError`
    and nothing is put in place.
    """
    global _write_guard
    _write_guard = guard


def atomic_write(path: str | os.PathLike[str], write: Callable[[str], object]) -> Path:
    """Call ``write(tmp_path)`` to produce the file, then move it to ``path`` atomically."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=TMP_SUFFIX, dir=target.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        if _write_guard is not None and not _write_guard():
            from lpvlane.errors import OutputError

            raise OutputError(f"{target}: not written (the process that started this worker "
                              "has exited)")
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Atomic binary write."""
    return atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Atomic UTF-8 text write."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _sanitize(obj: Any) -> Any:
    """Replace non-finite floats by None so the JSON stays standard."""
    if isinstance(obj, dict):
        return {k: _sanitize(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_sanitize(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _sanitize(obj.tolist())
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj


def atomic_write_json(path: str | os.PathLike[str], obj: Any, indent: int = 2) -> Path:
    """Atomic JSON write (numpy arrays and scalars converted; NaN and inf written as null)."""
    text = json.dumps(_sanitize(obj), indent=indent, default=_json_default, allow_nan=False)
    return atomic_write_text(path, text + "\n")


def atomic_savez(path: str | os.PathLike[str], **arrays: Any) -> Path:
    """Atomic ``np.savez_compressed``."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def atomic_save_figure(fig: Any, path: str | os.PathLike[str], **savefig_kw: Any) -> Path:
    """Save a matplotlib figure atomically; the format follows the extension (default png)."""
    p = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=(p.suffix.lstrip(".") or "png"), **savefig_kw)
    return atomic_write_bytes(p, buf.getvalue())


def sha256_file(path: str | os.PathLike[str], chunk_bytes: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's content."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk_bytes), b""):
            h.update(block)
    return h.hexdigest()


def canonical(obj: Any) -> Any:
    """A JSON-ready, order-independent view of dataclasses, mappings, arrays and scalars."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        obj = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): canonical(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [canonical(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return canonical(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return repr(obj)  # JSON has no NaN/inf; finite floats are exact through json.dumps
    if isinstance(obj, Path):
        return str(obj)
    return obj


def sha256_obj(obj: Any) -> str:
    """Hex SHA-256 of :func:`canonical` ``(obj)`` (same value -> same hash, any key order)."""
    text = json.dumps(canonical(obj), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
