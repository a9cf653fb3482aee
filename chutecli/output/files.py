"""Output folders: checked before a run computes, locked while it writes, left holding one run's files.

A run opens its folder with :class:`OutputFolder` before the work starts:

- the folder is checked for writability by creating and removing a probe, so
  that an unusable ``--out`` fails at once (exit 2), not after the work;
- a lock file (``.chute.lock``, an ``flock`` that the kernel drops when the
  process dies, however it dies) refuses a second run writing the same folder;
- temporary folders of runs that died (``.chute-tmp-*``) are removed, in
  the folder and in the subfolders chute makes there;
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
#: An exit code after which a run keeps what it finished, as after an interrupt (a worker process died).
KEEP_PARTIAL_EXIT = 75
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
    ``SystemExit``/``click`` exit with code 0; interrupted (Ctrl-C, exit
    130) when it ends by KeyboardInterrupt: its finished files are kept
    and added to the manifest; failed otherwise: what it wrote is removed
    (files reused from an earlier run, :meth:`keep`, are never removed).
    """

    def __init__(self, root: Path, where: str):
        # One resolution of the path for everything (``link/../out`` means what the OS makes of it,
        # where the writers will write), so that no check and no write disagree about the folder.
        self.given = Path(root)
        self.root = Path(os.path.realpath(root))
        self.where = where
        self.written: set[str] = set()
        self.kept: set[str] = set()
        self._created: list[Path] = []
        self._lock_fd = None

    # -- opening ---------------------------------------------------------------
    def __enter__(self) -> "OutputFolder":
        check_writable(self.given, self.where)  # the path as given: a dangling link is refused there
        # the subfolders chute writes into, and what is in them, must not lead out through a link
        subs = ["inclinations", "rows", *[p.name for p in self._subfolders("compare-")]]
        folders = [f for sub in subs for f in (self.root / sub, self.root / sub / "inclinations")]
        inner = [q for f in folders if f.is_dir() and not f.is_symlink() for q in f.iterdir()]
        for p in folders + inner:
            if p.is_symlink():
                raise OutputError(f"{self.where}: {p.relative_to(self.root)} is a link; chute writes only "
                                  f"inside the output folder (remove the link)")
        for name, kind in ((MANIFEST, "the manifest"), (LOCK, "the lock file")):
            p = self.root / name
            if (p.exists() or p.is_symlink()) and (p.is_dir() or p.is_symlink()):
                raise OutputError(f"{self.where}: {name}, the name of {kind}, is taken by a folder or a link")
        self._make_folders()
        try:
            self._lock()
        except OutputError:
            # Another run holds the folder: touch nothing of it, not even folders this process made,
            # which that run may already be writing into.
            self._created = []
            raise
        except BaseException:
            self._remove_created()
            raise
        self._clean_stale()
        _ACTIVE.append(self)
        return self

    def _make_folders(self):
        """Create the folder level by level, remembering only the levels this process made."""
        missing = []
        p = self.root
        while not p.exists():
            missing.append(p)
            p = p.parent
        for level in reversed(missing):
            try:
                level.mkdir()
                self._created.insert(0, level)  # deepest first
            except FileExistsError:
                continue  # another process made it at the same moment: it is not ours to remove
            except OSError as exc:
                self._remove_created()
                raise OutputError(f"{self.where}: cannot create the folder: {_why(exc)}") from None

    def _lock(self):
        try:
            import fcntl
        except ImportError:  # Windows: no advisory locks here; runs are not protected from each other
            return
        path = self.root / LOCK
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise OutputError(f"{self.where}: cannot create the lock file {LOCK}: {_why(exc)}") from None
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
        """Temporary folders of runs that died, in this folder and the subfolders chute makes in it.

        No live run can own them while this one holds the lock; nested output
        folders of other runs (with their own lock) and folders chute does not
        make are not looked into.
        """
        folders = [self.root]
        for sub in ("inclinations", *[p.name for p in self._subfolders("compare-")]):
            folders.append(self.root / sub)
            folders.append(self.root / sub / "inclinations")
        folders += [p for f in list(folders) if f.name == "inclinations" for p in self._subfolders("theta-", f)]
        rows = self.root / "rows"
        folders += [rows, *self._subfolders("theta_deg=", rows)]
        ours = re.compile(re.escape(STAGE_PREFIX))
        for folder in folders:
            if folder != self.root and (folder / LOCK).exists():
                continue
            for p in _stale(folder, ours):
                shutil.rmtree(p, ignore_errors=True)
            if folder.parent.name == "inclinations" and folder.name.startswith("theta-"):
                try:
                    folder.rmdir()  # an inclination whose run died before it finished: nothing left in it
                except OSError:
                    pass

    def _subfolders(self, prefix: str, parent: Path | None = None) -> list[Path]:
        parent = self.root if parent is None else parent
        try:
            return [p for p in parent.iterdir() if p.is_dir() and not p.is_symlink() and p.name.startswith(prefix)]
        except OSError:
            return []

    # -- during the run ----------------------------------------------------------
    def _relative(self, path: Path) -> str | None:
        try:
            return Path(os.path.realpath(path)).relative_to(self.root).as_posix()
        except ValueError:
            return None

    def _inside(self, rel: str) -> Path | None:
        """The file ``rel`` of the manifest, if it really lies in this folder (no ``..``, no link out)."""
        if ".." in Path(rel).parts or Path(rel).is_absolute():
            return None
        path = self.root / rel
        try:
            Path(os.path.realpath(path.parent)).relative_to(self.root)
        except ValueError:
            return None
        return path

    def record(self, path: Path):
        """Count a file as written by this run (if it lies in this folder)."""
        rel = self._relative(path)
        if rel is not None:
            self.written.add(rel)

    def keep(self, folder: Path, names=("curves.csv", "jumps.csv", "result.json")):
        """Count the result files ``names`` in ``folder`` (e.g. a finished inclination reused by --resume) as
        this run's; they are never removed if the run fails.  Other files there are not chute's."""
        for name in names:
            p = Path(folder) / name
            rel = self._relative(p)
            if rel is not None and p.is_file():
                self.kept.add(rel)

    # -- closing -----------------------------------------------------------------
    def __exit__(self, exc_type, exc, tb):
        try:
            code = getattr(exc, "exit_code", getattr(exc, "code", None)) if exc is not None else 0
            if exc is None or (code == 0 and not isinstance(exc, KeyboardInterrupt)):
                self._commit()
            elif isinstance(exc, KeyboardInterrupt) or code in (130, KEEP_PARTIAL_EXIT):
                self._commit(remove=False)  # interrupted: what is finished stays, for --resume, and is listed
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

    def _commit(self, remove: bool = True):
        ours = self.written | self.kept
        if not ours:  # a run that wrote nothing replaces nothing
            return
        previous = self._previous()
        if remove:
            for rel in sorted(previous - ours):
                path = self._inside(rel)
                if path is None:
                    continue  # a manifest edited by hand: never reach outside the folder
                if path.is_file() or path.is_symlink():
                    path.unlink(missing_ok=True)
                    self._prune(path.parent)
            listed = ours
        else:
            listed = ours | {rel for rel in previous if (self.root / rel).exists()}
        write_atomic(self.root / MANIFEST, json.dumps({"files": sorted(listed)}, indent=1) + "\n")

    def _discard(self):
        for rel in self.written - self.kept:
            path = self.root / rel
            path.unlink(missing_ok=True)
            self._prune(path.parent)
        self.written.clear()
        # folders chute made for files that never arrived (a write that failed half way)
        for folder in sorted((p for p in self.root.rglob("*") if p.is_dir() and not p.is_symlink()
                              and p.name.startswith(("theta-", "inclinations", "compare-", "rows", "theta_deg="))),
                             key=lambda p: -len(p.parts)):
            try:
                folder.rmdir()
            except OSError:
                pass
        self._remove_created()

    def _prune(self, folder: Path):
        """Remove folders left empty, up to (not including) the root."""
        root = self.root
        folder = Path(os.path.realpath(folder))
        while folder != root and root in folder.parents:
            try:
                folder.rmdir()
            except OSError:
                return
            folder = folder.parent

    def _remove_created(self):
        if not self._created:
            return
        if self._lock_fd is not None:
            (self.root / LOCK).unlink(missing_ok=True)  # only a lock this process holds
        for p in self._created:  # deepest first; only folders that are empty again
            try:
                p.rmdir()
            except OSError:
                break
        self._created = []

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
    # realpath: tempfile makes its names absolute by collapsing ``..`` as text, which disagrees with the
    # system about ``link/../out``
    lexical = Path(os.path.abspath(target))
    target = Path(os.path.realpath(target))
    for folder in _ACTIVE:  # a subfolder of an open output folder must not lead out of it through a link
        if lexical == folder.given.absolute() or folder.given.absolute() in lexical.parents:
            if target != folder.root and folder.root not in target.parents:
                raise OutputError(f"{folder.where}: {lexical.relative_to(folder.given.absolute())} leads out of "
                                  f"the output folder through a link; chute writes only inside it")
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
    path = Path(os.path.realpath(Path(path).parent)) / Path(path).name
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


def jsonable(value):
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    return value


def to_json(data) -> str:
    return json.dumps(jsonable(data), indent=2, ensure_ascii=False) + "\n"
