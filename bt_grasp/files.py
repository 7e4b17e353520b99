"""Files read only when they are what they claim, and written whole or not at all.

:func:`unreadable` says why a path cannot be read as a file (missing, a folder,
a device or a pipe, too large) before anything opens it.  A writer that is
interrupted (Ctrl-C, SIGTERM, an exception) leaves the old file, or none:

A file is written under a temporary name in its own folder (so the rename
never crosses a file system) and renamed over its final name once complete;
``os.replace`` is atomic on POSIX and Windows.  The temporary name keeps the
final suffix, for writers that choose a format by it (PIL) or append one
when it is missing (``numpy.save``).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write; renamed to ``path`` when the block ends normally, removed when it raises.

    A symbolic link is written through (its target is replaced, the link kept), and an existing path that is not a
    regular file (``/dev/null``, ``/dev/stdout``, a pipe) is written in place: no rename may replace a device."""
    path = Path(path)
    if path.is_symlink():
        path = path.resolve()
    if path.exists() and not path.is_file():
        yield path
        return
    temporary = path.with_name(f".{path.name}.tmp-{os.getpid()}{path.suffix}")
    try:
        yield temporary
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> None:
    """``Path(path).write_text(text)`` (UTF-8), atomically."""
    with replacing(path) as temporary:
        temporary.write_text(text, encoding="utf-8")


def write_bytes(path: str | Path, data: bytes) -> None:
    """``Path(path).write_bytes(data)``, atomically."""
    with replacing(path) as temporary:
        temporary.write_bytes(data)


def unreadable(path: str | Path, max_bytes: int, what: str = "file") -> str | None:
    """Why ``path`` cannot be read as a ``what`` of at most ``max_bytes`` bytes (a phrase: "no such file", "it is a folder,
    not a file", ...), or None when it can; nothing is opened."""
    path = Path(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        return "no such file" + ("" if path.parent.is_dir() else f" (nor the folder '{path.parent}')")
    except NotADirectoryError:
        return "a part of the path is a file, not a folder"
    except OSError as exc:
        return str(exc.strerror or exc)
    if stat.S_ISDIR(info.st_mode):
        return f"it is a folder, not a {what}"
    if not stat.S_ISREG(info.st_mode):
        kind = "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode) else "a pipe" if stat.S_ISFIFO(info.st_mode) \
            else "a socket" if stat.S_ISSOCK(info.st_mode) else "not a regular file"
        return f"it is {kind}, not a regular file"
    if info.st_size > max_bytes:
        return f"it is {info.st_size:,} bytes, more than the {max_bytes:,} a {what} may have: refused before reading"
    return None
