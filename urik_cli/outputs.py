"""Atomic output writing: every file goes to a temporary name in its folder, and only when all
of them are written are they renamed into place. An interrupted or failed run leaves either the
previous files or none, never a truncated one."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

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
                else:  # an iterable of text chunks, written as they come (bounded memory)
                    for part in data:
                        f.write(part.encode("utf-8"))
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


def _cleanup(paths: list[str]) -> None:
    for p in paths:
        try:
            os.unlink(p)
        except OSError:
            pass
