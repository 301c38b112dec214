"""One output set per folder: everything a run writes appears together or not at all.

Design (staging directory + intent journal, rolled forward):

1. The run takes the folder's lock (`flock` on the folder itself on POSIX, so no lock file is
   left behind and a killed process releases it; elsewhere an ``O_EXCL`` lock file naming the
   owner's pid, taken over when that pid is gone). A second run is refused, not queued.
2. Every file of the new set is written into a sibling staging directory inside the folder
   (``.urik-stage-*``, same file system) and fsync'ed.
3. The commit point: a journal ``.urik-commit.json`` naming the staging directory, the files to
   install and the urik-owned files of the old set to remove, is renamed into place.
4. Signals held (SIGINT/SIGTERM), the old files are hard-linked into the staging directory as
   backups, the new files renamed over the old ones, the stale ones unlinked; then the staging
   directory and the journal are removed.

An error before step 3 (bad input, disk full, SIGINT/SIGTERM) deletes the staging directory: the
old set stays. A failed rename in step 4 restores the backups: the old set stays. A process
killed (SIGKILL, power loss) inside step 4 leaves the journal; the next urik run on the folder
(every writer and `urik export-urscript`/`urik plot` recover first, under the lock) finishes the
renames, so the folder then holds the new set. A directory swap was not chosen because an output
folder may hold the user's own files (often the input itself), which must not move; a manifest
file was not chosen because the folder should hold the outputs and nothing else.

Which files urik owns: the names it writes (``joints.csv``, ``report.json``, ``*.script``,
``program_stream.py``, the figures, ``compare.json``/``.png``) when their content says so
(joints.csv header, "urik" in the first bytes, a PNG signature). Nothing else is ever deleted.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import re
import shutil
import signal
import tempfile
import threading
from collections.abc import Collection, Iterable, Iterator
from pathlib import Path
from typing import BinaryIO

from .errors import OptionError, OutputError, opt

__all__ = ["ensure_dir", "write_files", "OutputSet", "recover", "reading", "OWNED", "FIGURES",
           "SOLVE_FILES", "COMPARE_FILES"]

FIGURES = ("joints.png", "factors.png", "speeds.png", "tcp_path.png")
COMPARE_FILES = ("compare.json", "compare.png")
#: Files of a `urik solve` set (it replaces every urik-owned file of the folder).
SOLVE_FILES = ("joints.csv", "report.json", "program.script", "program_call.script",
               "program_stream.py",
               "trajectory.yaml", *FIGURES)
OWNED = (*SOLVE_FILES, *COMPARE_FILES)
JOURNAL = ".urik-commit.json"
STAGE_PREFIX = ".urik-stage-"
_LOCK_FILE = ".urik.lock"  # only where flock is missing
_LEGACY_TMP = re.compile(r"^\.(joints|report|program|program_stream|factors|speeds|tcp_path|"
                         r"compare)[.].*(\.tmp|\.tmp\.png|\.bak)$")
_PNG = b"\x89PNG\r\n\x1a\n"
_JOINTS_HEAD = b"step,t,q1,q2,q3,q4,q5,q6,"
_ACTIVE: dict[str, Path] = {}  # staging directory -> folder, of this process's open sets


def ensure_dir(path: Path) -> Path:
    """Create ``path`` (and parents) or raise OutputError naming it."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create output folder: {e.strerror or e}", where=str(path),
                          fix=f"choose a writable folder with {opt('out')}") from None
    if not path.is_dir():
        raise OutputError("not a folder", where=str(path), fix=f"choose a folder with {opt('out')}")
    if not os.access(path, os.W_OK):
        raise OutputError("output folder is not writable", where=str(path),
                          fix=f"choose a writable folder with {opt('out')}")
    return path


# --------------------------------------------------------------------------- ownership


def _head(p: Path, n: int = 1024) -> bytes:
    try:
        with open(p, "rb") as f:
            return f.read(n)
    except OSError:
        return b""


def _is_owned(p: Path) -> bool:
    """``p`` was written by urik (name and content agree)."""
    name = p.name
    if name in FIGURES or name == "compare.png":
        return _head(p, 8) == _PNG
    if name == "joints.csv":
        return _head(p, len(_JOINTS_HEAD)) == _JOINTS_HEAD
    if name in ("report.json", "compare.json", "program_stream.py", "trajectory.yaml") or \
            name.endswith(".script"):
        return b"urik" in _head(p)
    return False


def _owned_files(folder: Path) -> set[str]:
    out = set()
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return out
    for e in entries:
        if (e.name in OWNED or e.name.endswith(".script")) and e.is_file(follow_symlinks=False):
            if _is_owned(folder / e.name):
                out.add(e.name)
    return out


# --------------------------------------------------------------------------- lock


class _Lock:
    """Exclusive lock of a folder: flock on the folder (POSIX), else a pid lock file."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.fd: int | None = None
        self.file: Path | None = None

    def acquire(self) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            self._acquire_file()
            return
        for _ in range(3):
            fd = os.open(self.folder, os.O_RDONLY)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise self._busy() from None
            try:  # the run that made the folder may have removed it since it was opened
                same = os.path.samestat(os.fstat(fd), os.stat(self.folder))
            except OSError:
                same = False
            if same:
                self.fd = fd
                return
            os.close(fd)
            ensure_dir(self.folder)
        raise self._busy()

    def _busy(self, pid: str = "") -> OutputError:
        who = f" (pid {pid})" if pid else ""
        return OutputError(f"another urik run{who} is writing into this folder",
                           where=str(self.folder),
                           fix="wait for it to finish, or choose another output folder")

    def _acquire_file(self) -> None:
        p = self.folder / _LOCK_FILE
        for _ in range(2):
            try:
                fd = os.open(p, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = _head(p, 32).decode("ascii", "replace").strip()
                if pid.isdigit() and not _pid_alive(int(pid)):
                    with contextlib.suppress(OSError):
                        p.unlink()  # stale: its owner was killed
                    continue
                raise self._busy(pid) from None
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            self.file = p
            return
        raise self._busy()

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing drops the flock
            self.fd = None
        if self.file is not None:
            with contextlib.suppress(OSError):
                self.file.unlink()
            self.file = None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


# --------------------------------------------------------------------------- recovery


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - file systems without directory fsync
        pass
    finally:
        os.close(fd)


def _plain(name: object) -> bool:
    return isinstance(name, str) and name not in ("", ".", "..") and "/" not in name and (
        os.sep not in name) and "\0" not in name


def recover(folder: Path) -> None:
    """Finish a commit that a killed process left (journal present: roll forward) and delete
    staging directories and temporary files of runs that never reached their commit. Call with
    the folder's lock held."""
    folder = Path(folder)
    j = folder / JOURNAL
    if j.is_file():
        try:
            doc = json.loads(j.read_text(encoding="utf-8"))
            stage = folder / doc["stage"]
            install, remove = list(doc["install"]), list(doc["remove"])
            ok = _plain(doc["stage"]) and all(map(_plain, install + remove))
        except (OSError, ValueError, KeyError, TypeError):
            ok = False
        if ok:
            for name in install:
                src = stage / name
                if src.is_file():
                    os.replace(src, folder / name)
            for name in remove:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(folder / name)
            _fsync_dir(folder)
        j.unlink(missing_ok=True)
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for e in entries:
        if e.name.startswith(STAGE_PREFIX) and e.is_dir(follow_symlinks=False):
            shutil.rmtree(folder / e.name, ignore_errors=True)
        elif _LEGACY_TMP.match(e.name) and e.is_file(follow_symlinks=False):
            with contextlib.suppress(OSError):
                os.unlink(folder / e.name)


@contextlib.contextmanager
def reading(folder: str | Path) -> Iterator[None]:
    """Hold ``folder``'s lock while its set is read, so that no run commits into it meanwhile,
    and finish a commit a killed run left there first. A folder urik cannot lock or repair
    (read-only, missing) is read as it is."""
    folder = Path(folder)
    lock = _Lock(folder)
    try:
        lock.acquire()
    except FileNotFoundError:
        yield
        return
    except PermissionError:  # pragma: no cover - unreadable folder: reading fails anyway
        yield
        return
    try:
        with contextlib.suppress(OSError):
            recover(folder)
        yield
    finally:
        lock.release()


# --------------------------------------------------------------------------- the set


#: Set by the command line's SIGINT/SIGTERM handlers (`note_interrupt`): a set whose commit
#: has not begun is then discarded even where the KeyboardInterrupt itself was lost (raised
#: inside a finalizer, where Python only prints it, the run went on).
_INTERRUPTED = threading.Event()


def note_interrupt() -> None:
    """Record a SIGINT/SIGTERM: no output set commits after it (`OutputSet.commit`)."""
    _INTERRUPTED.set()


def clear_interrupt() -> None:
    _INTERRUPTED.clear()


def interrupted() -> bool:
    """Whether a SIGINT/SIGTERM was recorded since `clear_interrupt`."""
    return _INTERRUPTED.is_set()


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT/SIGTERM wait until the block ends (then they act as usual)."""
    sigs = {signal.SIGINT, signal.SIGTERM}
    can = (hasattr(signal, "pthread_sigmask")
           and threading.current_thread() is threading.main_thread())
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs) if can else None
    try:
        yield
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


class OutputSet:
    """The files one run writes into ``folder``, committed together (see the module docstring).

    ``replaces``: the names this run is responsible for: those it writes replace the old ones,
    those it does not write are removed when urik owns them. None (`urik solve`): every
    urik-owned file of the folder. ``inputs``: files the run reads; an output that would
    overwrite or remove one of them is refused (``option`` names the flag in the message).
    A file of the set is not written over a non-empty file urik did not write unless its name
    is in ``overwrite`` (the user named it, e.g. ``-o``): the commit is refused instead.

    Use as a context manager; `write` files (or write into `stage` directly), then `commit`.
    Leaving the block without a commit (error, SIGINT, SIGTERM) discards what was staged.
    """

    def __init__(self, folder: str | Path, *, replaces: Collection[str] | None = None,
                 inputs: Iterable[str | Path | None] = (), option: str = opt("out"),
                 overwrite: Collection[str] = ()) -> None:
        self.folder = Path(folder)
        self.overwrite = set(overwrite)
        self.replaces = None if replaces is None else set(replaces)
        self.inputs = [Path(p) for p in inputs if p is not None]
        self.option = option
        self._lock = _Lock(self.folder)
        self._stage: Path | None = None
        self._names: list[str] = []
        self._created = False
        self.committed = False

    # ---- lifecycle
    def __enter__(self) -> OutputSet:
        self._check_inputs()
        self._created = not self.folder.exists()
        ensure_dir(self.folder)
        self._lock.acquire()  # (refused: the folder is another run's now; it stays)
        try:
            try:
                recover(self.folder)
                self._stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=self.folder))
            except OSError as e:
                raise _out_error(e, self.folder) from None
            _ACTIVE[str(self._stage)] = self.folder
        except BaseException:
            self._drop_created()  # (while the lock is held: no other run is inside it)
            self._lock.release()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            if self._stage is not None:
                _ACTIVE.pop(str(self._stage), None)
                shutil.rmtree(self._stage, ignore_errors=True)
                self._stage = None
        finally:
            if not self.committed:
                self._drop_created()  # (the lock still held, as in __enter__)
            self._lock.release()

    def _drop_created(self) -> None:
        if self._created:
            with contextlib.suppress(OSError):
                self.folder.rmdir()  # only when still empty

    def _check_inputs(self) -> None:
        names = set(OWNED) if self.replaces is None else self.replaces
        for inp in self.inputs:
            if not inp.exists():
                continue
            here = self.folder / inp.name
            touched = inp.name in names or (self.replaces is None and inp.name.endswith(".script"))
            if touched and here.exists() and _same_file(here, inp):
                raise OptionError(f"{self.option} would overwrite the input {inp}",
                                  where=str(self.folder / inp.name),
                                  fix=f"choose another {self.option}")

    # ---- staging
    @property
    def stage(self) -> Path:
        """The staging directory (files written here are part of the set at commit)."""
        if self._stage is None:
            raise RuntimeError("OutputSet used outside its with-block")
        return self._stage

    def file(self, name: str) -> Path:
        """Staging path of ``name`` (a plain file name)."""
        if not _plain(name):
            raise OutputError(f"not a plain file name: {name!r}", where=str(self.folder))
        return self.stage / name

    def write(self, name: str, data: str | bytes | Iterable[str]) -> Path:
        """Write ``name`` into the staging directory (fsync'ed)."""
        path = self.file(name)
        try:
            _write_one(path, data)
        except OSError as e:
            raise _out_error(e, self.folder / name) from None
        return path

    # ---- commit
    def commit(self) -> list[Path]:
        """Make the staged files the folder's set (atomically, see the module docstring) and
        return their final paths."""
        stage = self.stage
        try:
            names = sorted(e.name for e in os.scandir(stage)
                           if e.is_file(follow_symlinks=False) and not e.name.startswith("."))
            for n in names:  # everything staged is on disk before the commit point
                _fsync_file(stage / n)
            _fsync_dir(stage)
            old = _owned_files(self.folder)
            for n in names:
                self._refuse_foreign(n, old)
            scope = old if self.replaces is None else old & self.replaces
            remove = sorted(scope - set(names))
            journal = {"stage": stage.name, "install": names, "remove": remove}
            jtmp = stage / ".journal"
            _write_one(jtmp, json.dumps(journal))
        except OSError as e:
            raise _out_error(e, self.folder) from None
        with _signals_held():
            if _INTERRUPTED.is_set():  # (its KeyboardInterrupt may have been lost on the way)
                raise KeyboardInterrupt
            self._apply(stage, jtmp, names, remove)
            self.committed = True
        return [self.folder / n for n in names]

    def _refuse_foreign(self, name: str, owned: set[str]) -> None:
        """A file of the new set may replace an urik file, an empty file, or one the user
        named explicitly (``overwrite``); anything else is the user's and is kept."""
        target = self.folder / name
        if name in owned or name in self.overwrite or not os.path.lexists(target):
            return
        if target.is_file() and not target.is_symlink() and target.stat().st_size == 0:
            return
        raise OptionError(f"{name} exists and was not written by urik: not replaced",
                          where=str(target),
                          fix=f"move it away or choose another {self.option}")

    def _apply(self, stage: Path, jtmp: Path, names: list[str], remove: list[str]) -> None:
        folder = self.folder
        jpath = folder / JOURNAL
        backups: dict[str, Path | None] = {}
        done: list[str] = []
        bdir = stage / ".old"
        try:
            os.replace(jtmp, jpath)  # the commit point
            _fsync_dir(folder)
            bdir.mkdir()
            for n in names + remove:
                target = folder / n
                if target.is_file():
                    bak = bdir / n
                    try:
                        os.link(target, bak)
                    except OSError:
                        shutil.copy2(target, bak)
                    backups[n] = bak
                else:
                    backups[n] = None
            for n in names:
                os.replace(stage / n, folder / n)
                done.append(n)
            for n in remove:
                os.unlink(folder / n)
                done.append(n)
            _fsync_dir(folder)
            jpath.unlink()
        except OSError as e:
            with contextlib.suppress(OSError):
                jpath.unlink()  # no roll-forward of a commit being rolled back
            for n in done:
                with contextlib.suppress(OSError):
                    bak = backups.get(n)
                    if bak is None:
                        os.unlink(folder / n)
                    else:
                        os.replace(bak, folder / n)
            _fsync_dir(folder)
            raise _out_error(e, folder) from None


def _out_error(e: OSError, where: Path) -> OutputError:
    return OutputError(f"cannot write output: {e.strerror or e}", where=str(where),
                       fix="check the folder's permissions and free space")


def _fsync_file(p: Path) -> None:
    fd = os.open(p, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_one(path: Path, data: str | bytes | Iterable[str]) -> None:
    fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY | getattr(os, "O_BINARY", 0),
                 0o666)  # the umask applies, as for open()
    with os.fdopen(fd, "wb") as f:
        if isinstance(data, (str, bytes)):
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
        else:
            _write_chunks(f, data)
        f.flush()
        os.fsync(f.fileno())


def write_files(files: dict[Path, str | bytes | Iterable[str]]) -> list[Path]:
    """Write ``files`` as one set per folder (an `OutputSet` replacing exactly those names).
    Files aimed at the staging directory of an open set are written straight into it."""
    by_folder: dict[Path, dict[str, str | bytes | Iterable[str]]] = {}
    for path, data in files.items():
        by_folder.setdefault(Path(path).parent, {})[Path(path).name] = data
    out: list[Path] = []
    for folder, named in by_folder.items():
        if str(folder) in _ACTIVE:
            for name, data in named.items():
                p = folder / name
                try:
                    p.unlink(missing_ok=True)
                    _write_one(p, data)
                except OSError as e:  # named by its final place, not the staging directory
                    raise _out_error(e, _ACTIVE[str(folder)] / name) from None
                out.append(p)
            continue
        with OutputSet(folder, replaces=named, overwrite=named) as s:
            for name, data in named.items():
                s.write(name, data)
            out += s.commit()
    return out


def _write_chunks(f: BinaryIO, chunks: Iterable[str]) -> None:
    """Write text chunks as they are produced (bounded memory). A writer thread takes each
    encoded chunk while the next is produced: the write system call releases the GIL, so
    formatting and the kernel's page-cache work overlap on a second core."""
    q: queue.Queue[bytes | None] = queue.Queue(maxsize=2)
    failed: list[BaseException] = []

    def writer() -> None:
        while (buf := q.get()) is not None:
            if not failed:
                try:
                    f.write(buf)
                except BaseException as e:  # re-raised in the calling thread
                    failed.append(e)

    th = threading.Thread(target=writer, name="urik-writer", daemon=True)
    th.start()
    try:
        for part in chunks:
            if failed:
                break
            q.put(part.encode("utf-8"))
    finally:
        q.put(None)
        th.join()
    if failed:
        raise failed[0]
