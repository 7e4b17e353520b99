"""Files written whole or not at all: a writer that is interrupted (Ctrl-C, SIGTERM, an exception) leaves the old file, or none.

A file is written under a temporary name in its own folder (so the rename
never crosses a file system) and renamed over its final name once complete;
``os.replace`` is atomic on POSIX and Windows.  The temporary name keeps the
final suffix, for writers that choose a format by it (PIL) or append one
when it is missing (``numpy.save``).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write; renamed to ``path`` when the block ends normally, removed when it raises."""
    path = Path(path)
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
