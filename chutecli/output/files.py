"""Output folders: checked before a run computes, locked while it writes, left holding one run's files.

A run opens its folder with :class:`OutputFolder` before the work starts:

- the folder is checked for writability by creating and removing a probe, so
  that an unusable ``--out`` fails at once (exit 2), not after the work;
- a lock file (``.chute.lock``, an ``flock`` that the kernel drops when the
  process dies, however it dies) refuses a second run writing the same folder;
- temporary folders of runs that died (``.chute-tmp-*``, and the
  ``.<name>.xxxxxxxx`` of earlier versions) are removed;
- every set of files is written to a temporary folder inside it and renamed
  into place (:func:`staged_directory`), so no file is ever half written;
- when the run succeeds, the files that the previous run wrote (its manifest,
  ``.chute-manifest.json``) and this one did not are removed, and the new
  manifest lists this run's files: the folder holds one run's results, not a
  mix.  Files that no chute run wrote are never touched.  When the run fails,
  what it wrote is removed again (an interrupted sweep keeps its finished
  inclinations for ``--resume``), and a folder it created is removed.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..errors import OutputError

STAGE_PREFIX = ".chute-tmp-"
MANIFEST = ".chute-manifest.json"
LOCK = ".chute.lock"

#: The open output folders of this process: a staged write records its files with the one it lies in.
_ACTIVE: list["OutputFolder"] = []


def _why(exc: OSError) -> str:
    if exc.errno == errno.EROFS:
        return "read-only file system"
    if exc.errno in (errno.EACCES, errno.EPERM):
        return "permission denied"
    return exc.strerror or str(exc)


def check_writable(target: Path, where: str) -> Path:
    """Fail (:class:`OutputError`) unless ``target`` is, or can be made, a writable folder.

    Nothing is left behind: the probe is a temporary folder made and removed in
    ``target`` or in its nearest existing parent.
    """
    target = Path(target)
    try:
        existing = target
        while not existing.exists():
            if existing.is_symlink():
                raise OutputError(f"{where}: {existing} is a broken symbolic link")
            existing = existing.parent
        if not existing.is_dir():
            what = "the output folder" if existing == target else f"{existing}, a part of its path,"
            raise OutputError(f"{where}: {what} exists and is not a folder")
        probe = tempfile.mkdtemp(prefix=STAGE_PREFIX + "probe-", dir=existing)
        os.rmdir(probe)
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(f"{where}: cannot write there: {_why(exc)}") from None
    except ValueError as exc:  # a NUL in the path
        raise OutputError(f"{where}: not a usable path ({exc})") from None
    return target


def _stale(folder: Path, pattern: re.Pattern) -> list[Path]:
    try:
        return [p for p in folder.iterdir() if p.is_dir() and not p.is_symlink() and pattern.match(p.name)]
    except OSError:
        return []


class OutputFolder:
    """The output folder of one run (see the module docstring).

    Use as a context manager around the whole run, after the inputs are
    validated and before the work starts::

        with OutputFolder(target, "--out runs/x"):
            ...compute, then write with staged_directory(target)...

    The run counts as successful when the block ends normally or by
    ``SystemExit``/``click`` exit with code 0.
    """

    def __init__(self, root: Path, where: str):
        self.root = Path(root)
        self.where = where
        self.written: set[str] = set()
        self._created: list[Path] = []
        self._lock_fd = None

    # -- opening ---------------------------------------------------------------
    def __enter__(self) -> "OutputFolder":
        check_writable(self.root, self.where)
        missing = []
        p = self.root
        while not p.exists():
            missing.append(p)
            p = p.parent
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"{self.where}: cannot create the folder: {_why(exc)}") from None
        self._created = missing  # deepest first
        try:
            self._lock()
        except BaseException:
            self._remove_created()
            raise
        self._clean_stale()
        _ACTIVE.append(self)
        return self

    def _lock(self):
        try:
            import fcntl
        except ImportError:  # Windows: no advisory locks here; runs are not protected from each other
            return
        path = self.root / LOCK
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                try:
                    pid = os.read(fd, 32).decode(errors="replace").strip()
                finally:
                    os.close(fd)
                who = f" (process {pid})" if pid.isdigit() else ""
                raise OutputError(f"{self.where}: another chute run{who} is writing this folder now; wait for it "
                                  f"to finish or choose another output folder") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(path).st_ino
            except FileNotFoundError:
                same = False
            if same:  # not a lock file that its holder removed while this process waited on it
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._lock_fd = fd

    def _clean_stale(self):
        """Temporary folders of runs that died: no live run can own them while this one holds the lock."""
        ours = re.compile(re.escape(STAGE_PREFIX))
        # earlier versions staged next to the target, as `.<name>.` + mkdtemp's 8 characters
        older = re.compile(r"^\." + re.escape(self.root.name) + r"\.[a-z0-9_]{8}$")
        inclinations = re.compile(r"^\.theta-.*\.[a-z0-9_]{8}$")
        stale = _stale(self.root.parent, older)
        for folder in [self.root, *[p for p in self.root.rglob("*") if p.is_dir() and not p.is_symlink()]]:
            if folder.name.startswith(STAGE_PREFIX):
                continue
            stale += _stale(folder, ours)
            if folder.name == "inclinations":
                stale += _stale(folder, inclinations)
        for p in stale:
            shutil.rmtree(p, ignore_errors=True)

    # -- during the run ----------------------------------------------------------
    def record(self, path: Path):
        """Count a file as written by this run (if it lies in this folder)."""
        try:
            rel = Path(os.path.abspath(path)).relative_to(os.path.abspath(self.root))
        except ValueError:
            return
        self.written.add(rel.as_posix())

    def keep(self, folder: Path):
        """Count the files already in ``folder`` (e.g. a finished inclination reused by --resume) as this run's."""
        for p in Path(folder).rglob("*"):
            if p.is_file() and not any(part.startswith(STAGE_PREFIX) for part in p.parts):
                self.record(p)

    # -- closing -----------------------------------------------------------------
    def __exit__(self, exc_type, exc, tb):
        try:
            code = getattr(exc, "exit_code", getattr(exc, "code", None)) if exc is not None else 0
            if exc is None or (code == 0 and not isinstance(exc, KeyboardInterrupt)):
                self._commit()
            elif isinstance(exc, KeyboardInterrupt) or code == 130:
                pass  # interrupted: what is finished stays, for --resume
            else:
                self._discard()
        finally:
            if self in _ACTIVE:
                _ACTIVE.remove(self)
            self._unlock()
        return False

    def _previous(self) -> set[str]:
        try:
            data = json.loads((self.root / MANIFEST).read_text(encoding="utf-8"))
            return {str(f) for f in data.get("files", []) if isinstance(f, str)}
        except (OSError, ValueError, AttributeError):
            return set()

    def _commit(self):
        if not self.written:  # a run that wrote nothing replaces nothing
            return
        for rel in sorted(self._previous() - self.written):
            path = self.root / rel
            if ".." in Path(rel).parts or Path(rel).is_absolute():
                continue  # a manifest edited by hand: never reach outside the folder
            if path.is_file() or path.is_symlink():
                path.unlink(missing_ok=True)
                self._prune(path.parent)
        write_atomic(self.root / MANIFEST, json.dumps({"files": sorted(self.written)}, indent=1) + "\n")

    def _discard(self):
        for rel in self.written:
            path = self.root / rel
            path.unlink(missing_ok=True)
            self._prune(path.parent)
        self.written.clear()
        self._remove_created()

    def _prune(self, folder: Path):
        """Remove folders left empty, up to (not including) the root."""
        root = Path(os.path.abspath(self.root))
        folder = Path(os.path.abspath(folder))
        while folder != root and root in folder.parents:
            try:
                folder.rmdir()
            except OSError:
                return
            folder = folder.parent

    def _remove_created(self):
        if not self._created:
            return
        (self.root / LOCK).unlink(missing_ok=True)
        for p in self._created:  # deepest first; only folders that are empty again
            try:
                p.rmdir()
            except OSError:
                break

    def _unlock(self):
        if self._lock_fd is None:
            return
        try:
            (self.root / LOCK).unlink(missing_ok=True)
        except OSError:
            pass
        os.close(self._lock_fd)  # closing drops the flock
        self._lock_fd = None


def _record(path: Path):
    for folder in _ACTIVE:
        folder.record(path)


@contextmanager
def staged_directory(target: Path):
    """Yield a temporary directory; on success move its files into ``target``.

    The temporary directory lies inside ``target`` (same file system, and
    cleaned by the next run if this process dies) and each file is moved with
    an atomic rename, so an interrupted or failed run leaves no partial files
    behind.  On an exception nothing is moved.
    """
    target = Path(target)
    target.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=target))
    try:
        yield stage
        for item in sorted(stage.rglob("*")):
            if item.is_file():
                dest = target / item.relative_to(stage)
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(item, dest)
                _record(dest)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def write_atomic(path: Path, text: str):
    """Write one text file via a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        # mkstemp creates 0600; give the file the mode any other output gets.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    return value


def to_json(data) -> str:
    return json.dumps(_jsonable(data), indent=2, ensure_ascii=False) + "\n"
