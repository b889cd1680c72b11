"""Output paths that no crash, kill or second run can corrupt.

Two kinds of outputs:

* **single files** (``collect --out``, ``design --out``, ``simulate --out`` ...): check them
  with :func:`check_output_file` *before* computing anything; the write itself goes through
  :mod:`lpvlane.atomic` (temporary file + rename).
* **run folders** (``reproduce --out``, ``evaluate --out``): use :class:`OutputFolder`::

      with OutputFolder(out, "reproduce", inputs={"settings": sha256_obj(settings)}) as run:
          compute_into(run.staging)        # every artefact goes into the staging folder
          run.commit()                     # swap into ``out`` and write manifest.json

  On entry the folder is checked (one-line :class:`~lpvlane.errors.OutputError`), an exclusive
  ``fcntl`` lock is taken on ``out/.lpvlane.lock`` (a second run fails at once, naming the pid
  that holds it; the kernel releases the lock when the holder dies, even by ``kill -9``), and
  leftovers of killed runs (``.staging-*``, ``.trash-*``, ``*.tmp``) are removed. Until
  :meth:`OutputFolder.commit`, the previous complete run in ``out`` is untouched. ``commit``
  first marks ``manifest.json`` incomplete (``stage = "swap"``), moves the staged entries in,
  then writes the manifest with ``complete = true``, the inputs' hashes and the SHA-256 of every
  file. A run killed at any point leaves either the old complete run or a folder marked
  incomplete.

Readers call :func:`require_complete`, which refuses a folder without a manifest, one marked
incomplete, one whose files changed after the run (hash mismatch: stale) or one made from other
inputs.
"""

from __future__ import annotations

import datetime as _dt
import errno
from contextlib import contextmanager
import fcntl
import os
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Iterator

from lpvlane.atomic import TMP_SUFFIX, atomic_write_json, sha256_file
from lpvlane.errors import ConfigError, OutputError

#: File names inside a run folder.
LOCK_NAME = ".lpvlane.lock"
MANIFEST_NAME = "manifest.json"
MANIFEST_SCHEMA = "lpvlane.run/1"
_STAGING = ".staging-"
_TRASH = ".trash-"
_PRIVATE = (LOCK_NAME, MANIFEST_NAME)


def _nearest_existing(p: Path) -> Path:
    q = p
    while not q.exists() and not q.is_symlink():
        if q.parent == q:
            break
        q = q.parent
    return q


def _probe_writable(folder: Path, target: Path) -> None:
    """Create and remove a file in ``folder`` (os.access is not enough: root, read-only mounts)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".lpvlane-probe-", suffix=TMP_SUFFIX, dir=folder)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write into folder {folder} "
                          f"({exc.strerror or exc}); allowed: a writable location") from None


def check_output_file(path: str | os.PathLike[str], suffixes: Iterable[str] = (),
                      what: str = "--out") -> Path:
    """Check, before any computation, that a file can be written at ``path``.

    Raises :class:`OutputError` (one line) for a wrong suffix, an existing directory at
    ``path``, a file where a parent folder is needed, or a non-writable folder. Nothing is
    created.
    """
    p = Path(path)
    sfx = tuple(suffixes)
    if sfx and p.suffix.lower() not in sfx:
        raise OutputError(f"{what} {p}: the suffix must be {' or '.join(sfx)}")
    if p.is_dir():
        raise OutputError(f"{what} {p}: is a directory; allowed: a file path"
                          + (f" ({' or '.join(sfx)})" if sfx else ""))
    anc = _nearest_existing(p.parent if str(p.parent) else Path("."))
    if not anc.is_dir():
        raise OutputError(f"{what} {p}: {anc} is a file, not a folder")
    _probe_writable(anc, p)
    return p


def check_output_folder(path: str | os.PathLike[str], what: str = "--out") -> Path:
    """Check that ``path`` is (or can become) a writable folder; nothing is created."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{what} {p}: is an existing file; allowed: a folder path")
    anc = _nearest_existing(p)
    if not anc.is_dir():
        raise OutputError(f"{what} {p}: {anc} is a file, not a folder")
    _probe_writable(anc, p)
    return p


def clean_stale_tmp(folder: str | os.PathLike[str]) -> int:
    """Remove leftovers of killed writes and runs in ``folder`` (recursively); returns the count.

    Only lpvlane's own names are touched: ``.<name>.<random>.tmp`` (atomic writes),
    ``.staging-*`` and ``.trash-*`` folders (run folders).
    """
    root = Path(folder)
    n = 0
    if not root.is_dir():
        return 0
    for entry in list(root.iterdir()):
        if entry.is_dir() and not entry.is_symlink() and entry.name.startswith((_STAGING, _TRASH)):
            shutil.rmtree(entry, ignore_errors=True)
            n += 1
    for dirpath, _dirs, files in os.walk(root):
        for f in files:
            if f.startswith(".") and f.endswith(TMP_SUFFIX):
                try:
                    os.unlink(os.path.join(dirpath, f))
                    n += 1
                except FileNotFoundError:
                    pass
    return n


def _artefacts(root: Path) -> list[str]:
    """Relative paths of every artefact file in a run folder (private and hidden names skipped)."""
    out = []
    for dirpath, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        rel_dir = Path(dirpath).relative_to(root)
        for f in sorted(files):
            if f.startswith(".") or (rel_dir == Path(".") and f in _PRIVATE):
                continue
            out.append((rel_dir / f).as_posix())
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def read_manifest(folder: str | os.PathLike[str]) -> dict | None:
    """The manifest of a run folder, or None if there is none (or it is unreadable)."""
    from lpvlane.validation import read_json

    p = Path(folder) / MANIFEST_NAME
    if not p.is_file():
        return None
    try:
        data = read_json(p, "run manifest")
    except ConfigError:
        return None
    return data if data.get("schema") == MANIFEST_SCHEMA else None


def require_complete(folder: str | os.PathLike[str], inputs: Mapping[str, Any] | None = None,
                     check_hashes: bool = True, command: str | None = None) -> dict:
    """Refuse a run folder that is not one complete, unchanged run; returns its manifest.

    Parameters
    ----------
    folder : path of the run folder.
    inputs : expected input hashes (subset of the manifest's ``inputs``); a difference means
        the folder was made from other inputs (stale).
    check_hashes : recompute the SHA-256 of every listed file.
    command : expected producing command (e.g. ``"reproduce"``).

    Raises
    ------
    ConfigError
        One line naming the folder (and file) and what to do.
    """
    root = Path(folder)
    if not root.is_dir():
        raise ConfigError(f"{root}: not a folder (run `lpvlane reproduce --out {root}` first)")
    man = read_manifest(root)
    if man is None:
        raise ConfigError(f"{root}: no valid {MANIFEST_NAME}: not a complete lpvlane run folder "
                          f"(interrupted, or written by an older version); rerun it")
    if not man.get("complete"):
        raise ConfigError(f"{root}: incomplete run (stopped at stage {man.get('stage')!r}); "
                          "rerun it")
    if command is not None and man.get("command") != command:
        raise ConfigError(f"{root}: made by `lpvlane {man.get('command')}`, expected "
                          f"`lpvlane {command}`")
    for key, want in (inputs or {}).items():
        have = man.get("inputs", {}).get(key)
        if have != want:
            raise ConfigError(f"{root}: stale run: input {key!r} differs from the one it was made "
                              f"from ({str(have)[:12]} vs {str(want)[:12]}); rerun it")
    if check_hashes:
        for rel, digest in man.get("files", {}).items():
            p = root / rel
            if not p.is_file():
                raise ConfigError(f"{p}: listed in {MANIFEST_NAME} but missing; rerun the run")
            if sha256_file(p) != digest:
                raise ConfigError(f"{p}: changed after the run (SHA-256 differs from "
                                  f"{MANIFEST_NAME}); rerun the run")
    return man


class OutputFolder:
    """Exclusive, crash-safe writing of a run folder (see the module docstring).

    ``in_place=True`` is for resumable folders (``lpvlane evaluate``) whose results are written
    straight into :attr:`path`: an existing manifest is marked incomplete (``stage =
    "running"``) on entry, and :meth:`commit` records every file of the folder. Staged entries
    are still swapped in.

    Attributes
    ----------
    path : the final folder.
    staging : where the run writes its artefacts until :meth:`commit`.
    manifest : the manifest written by :meth:`commit` (None before).
    """

    def __init__(self, path: str | os.PathLike[str], command: str,
                 inputs: Mapping[str, Any] | None = None, what: str = "--out",
                 in_place: bool = False) -> None:
        self.path = Path(path)
        self.in_place = in_place
        self.command = command
        self.inputs = dict(inputs or {})
        self.what = what
        self.staging = self.path / f"{_STAGING}{os.getpid()}"
        self.manifest: dict | None = None
        self._fd: int | None = None
        self._started = ""

    # -- locking ---------------------------------------------------------------------------
    def __enter__(self) -> "OutputFolder":
        check_output_folder(self.path, self.what)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(f"{self.what} {self.path}: cannot create the folder or its lock "
                              f"({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise OutputError(f"{self.what} {self.path}: another lpvlane run (pid {holder}) "
                                  "is writing this folder; wait for it or choose another "
                                  "folder") from None
            raise OutputError(f"{self.what} {self.path}: cannot lock ({exc.strerror})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        try:
            clean_stale_tmp(self.path)
            self.staging.mkdir()
            if self.in_place and MANIFEST_NAME in os.listdir(self.path):
                # files are about to change in place: the folder is incomplete until commit
                self._started = _now()
                self._write_manifest(complete=False, stage="running")
        except BaseException:
            self._release()
            raise
        self._started = _now()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if self.staging.exists():
                shutil.rmtree(self.staging, ignore_errors=True)
        finally:
            self._release()

    def _release(self) -> None:
        if self._fd is not None:
            try:
                os.ftruncate(self._fd, 0)
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            finally:
                os.close(self._fd)
                self._fd = None

    # -- commit ----------------------------------------------------------------------------
    def _write_manifest(self, **fields: Any) -> dict:
        man = {"schema": MANIFEST_SCHEMA, "command": self.command, "pid": os.getpid(),
               "started_utc": self._started, "inputs": self.inputs, **fields}
        atomic_write_json(self.path / MANIFEST_NAME, man)
        return man

    def commit(self, extra: Mapping[str, Any] | None = None) -> dict:
        """Move the staged run into :attr:`path` and mark it complete; returns the manifest.

        Entries of the previous run that the new one does not have are removed, so the folder
        holds exactly one run. Files not listed in the old manifest (a user's own) are kept.
        """
        if self._fd is None:
            raise OutputError(f"{self.path}: commit() outside the `with OutputFolder(...)` block")
        old = read_manifest(self.path) or {}
        new_entries = sorted(e.name for e in self.staging.iterdir())
        self._write_manifest(complete=False, stage="swap")
        trash = self.path / f"{_TRASH}{os.getpid()}"
        trash.mkdir(exist_ok=True)
        for name in new_entries:
            src, dst = self.staging / name, self.path / name
            if dst.is_dir() and not dst.is_symlink():
                os.replace(dst, trash / name)
            os.replace(src, dst)
        new_files = set(_artefacts(self.path))
        staged = set()
        for name in new_entries:
            p = self.path / name
            staged |= ({name} if p.is_file() else
                       {f for f in new_files if f.startswith(name + "/")})
        if self.in_place:  # resumable folders: everything there now is this run
            staged = new_files
        for rel in old.get("files", {}):
            if rel not in staged and (self.path / rel).is_file():
                (self.path / rel).unlink()
        shutil.rmtree(trash, ignore_errors=True)
        files = {rel: sha256_file(self.path / rel) for rel in sorted(staged)}
        self.manifest = self._write_manifest(complete=True, stage="done",
                                             finished_utc=_now(), files=files,
                                             **dict(extra or {}))
        return self.manifest


def register_output(folder: str | os.PathLike[str], path: str | os.PathLike[str]) -> dict | None:
    """Add a file derived from a complete run (e.g. ``campaign.json``) to the run's manifest.

    The file then counts as part of that run: readers hash-check it, and the next run into
    the folder removes it with the rest of the old run (a derived result never outlives the
    artefacts it was computed from). Files outside ``folder`` are left alone (returns None).

    Raises
    ------
    OutputError
        Another run holds the folder's lock.
    ConfigError
        The folder is not a complete run.
    """
    root = Path(folder).resolve()
    p = Path(path).resolve()
    try:
        rel = p.relative_to(root).as_posix()
    except ValueError:
        return None
    require_complete(root, check_hashes=False)  # before creating anything
    fd = os.open(root / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise OutputError(f"{root}: another lpvlane run is writing this folder; "
                              f"{rel} was written but not registered") from None
        man = require_complete(root, check_hashes=False)
        man["files"] = {**man.get("files", {}), rel: sha256_file(p)}
        atomic_write_json(root / MANIFEST_NAME, man)
        return man
    finally:
        os.close(fd)


@contextmanager
def amend(folder: str | os.PathLike[str], command: str | None = None) -> Iterator[Path]:
    """Rewrite parts of a complete run in place (``lpvlane report`` redraws its figures).

    Takes the folder's lock (a run in progress: OutputError at once), requires a complete,
    unchanged run, marks it incomplete (``stage = "amend"``) while the block runs, then records
    the new hashes of the run's files and of files the block created and marks it complete
    again. If the block fails or the process is killed, the folder stays marked incomplete.
    """
    root = Path(folder)
    require_complete(root, command=command, check_hashes=False)  # before creating anything
    fd = os.open(root / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise OutputError(f"{root}: another lpvlane run is writing this folder; wait for "
                              "it") from None
        man = require_complete(root, command=command)
        before = set(_artefacts(root))
        atomic_write_json(root / MANIFEST_NAME, {**man, "complete": False, "stage": "amend"})
        yield root
        names = set(man.get("files", {})) | (set(_artefacts(root)) - before)
        files = {rel: sha256_file(root / rel) for rel in sorted(names) if (root / rel).is_file()}
        atomic_write_json(root / MANIFEST_NAME, {**man, "files": files, "complete": True,
                                                 "stage": "done", "amended_utc": _now()})
    finally:
        os.close(fd)
