"""Atomic output writing: every file goes to a temporary name in its folder, and only when all
of them are written are they renamed into place. An interrupted or failed run leaves either the
previous files or none, never a truncated one."""

from __future__ import annotations

import os
import queue
import tempfile
import threading
from collections.abc import Iterable
from pathlib import Path
from typing import BinaryIO

from .errors import OutputError

__all__ = ["ensure_dir", "write_files"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def ensure_dir(path: Path) -> Path:
    """Create ``path`` (and parents) or raise OutputError naming it."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create output folder: {e.strerror}", where=str(path),
                          fix="choose a writable folder with --out") from None
    if not os.access(path, os.W_OK):
        raise OutputError("output folder is not writable", where=str(path),
                          fix="choose a writable folder with --out")
    return path


def write_files(files: dict[Path, str | bytes | Iterable[str]]) -> list[Path]:
    """Write all ``files`` as one set: each goes to a temporary file (fsync'ed), then every
    temporary replaces its target. If a replace fails, the targets already replaced get their
    previous content back (kept as hard links until the end), so the folder holds either the
    previous set or the new one."""
    tmps: list[tuple[str, Path]] = []
    backups: list[tuple[str | None, Path]] = []
    mode = 0o666 & ~_umask()  # what open() would give; mkstemp makes 0600
    try:
        for path, data in files.items():
            ensure_dir(path.parent)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
            tmps.append((tmp, path))
            with os.fdopen(fd, "wb") as f:
                if isinstance(data, (str, bytes)):
                    f.write(data.encode("utf-8") if isinstance(data, str) else data)
                else:
                    _write_chunks(f, data)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, mode)
        for _, path in tmps:
            if path.exists():
                bak = f"{path.parent / ('.' + path.name)}.{os.getpid()}.bak"
                if os.path.exists(bak):
                    os.unlink(bak)
                os.link(path, bak)
                backups.append((bak, path))
            else:
                backups.append((None, path))
        done: list[tuple[str | None, Path]] = []
        try:
            for (tmp, path), bk in zip(tmps, backups):
                os.replace(tmp, path)
                done.append(bk)
        except OSError:
            for bak, path in done:  # roll back to the previous set
                try:
                    if bak is None:
                        os.unlink(path)
                    else:
                        os.replace(bak, path)
                except OSError:
                    pass
            raise
    except OSError as e:
        _cleanup([t for t, _ in tmps] + [b for b, _ in backups if b])
        raise OutputError(f"cannot write output: {e.strerror}",
                          where=str(getattr(e, "filename", "") or ""),
                          fix="check the folder's permissions and free space") from None
    except BaseException:
        _cleanup([t for t, _ in tmps] + [b for b, _ in backups if b])
        raise
    _cleanup([b for b, _ in backups if b])
    return [p for _, p in tmps]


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


def _cleanup(paths: list[str]) -> None:
    for p in paths:
        try:
            os.unlink(p)
        except OSError:
            pass
