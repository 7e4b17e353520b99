"""The harness of the bad-input suite: a bad input is a command line and the files it names, run as a user would run it.

Each :class:`Bad` case writes its files into a fresh folder, runs ``bt-grasp`` in this process under a time limit, and
checks the promises of the README: exit code 2 (or the one the case names), no traceback, nothing hangs, and a message
on stderr that names the culprit (the file and its line, or the option).  The ``test_bad_input_*.py`` files hold the
tables, one surface each; :func:`check` is what their tests call.
"""

from __future__ import annotations

import io
import re
import signal
import sys
from collections.abc import Callable, Mapping
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: Seconds a bad input may take before it counts as a hang.
TIME_LIMIT = 30.0

Files = Mapping[str, "bytes | str | Callable[[Path], None]"]


@dataclass(frozen=True)
class Bad:
    """One bad input.

    Attributes:
        surface: what it tests (``cli``, ``tree``, ``scene``, ``mesh``, ``cell``, ``weights``, ``log``, ``paths``).
        name: a short id (the test's id).
        argv: the ``bt-grasp`` arguments; ``{tmp}`` is the case's folder.
        files: files to write first, relative to ``{tmp}``: text, bytes, or a callable given the path.
        message: a regular expression the error message (stderr) must match: the file and line, or the option.
        code: the exit code expected (2: bad input).
    """

    surface: str
    name: str
    argv: tuple[str, ...]
    message: str
    files: Files = field(default_factory=dict)
    code: int = 2


class Hang(BaseException):
    """A bad input that ran past the time limit (a BaseException, so that no handler of the command can swallow it)."""


def run_cli(argv: list[str], seconds: float = TIME_LIMIT) -> tuple[int, str, str]:
    """``bt-grasp ARGV`` in this process: (exit code, stdout, stderr); a traceback that escapes is written to stderr as
    the interpreter would, with exit code 1; a run past ``seconds`` raises :class:`Hang`."""
    import traceback

    from bt_grasp.tools.cli import main

    out, err = io.StringIO(), io.StringIO()

    def alarm(signum: int, frame: Any) -> None:
        raise Hang(f"bt-grasp {' '.join(argv)} ran past {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        with redirect_stdout(out), redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse's own errors exit 2
                code = exc.code if isinstance(exc.code, int) else 1
            except Hang:
                raise
            except BaseException:  # noqa: BLE001  (what a user would see)
                traceback.print_exc(file=sys.stderr)
                code = 1
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    return int(code), out.getvalue(), err.getvalue()


def check(case: Bad, tmp: Path) -> None:
    """Write the case's files, run it, and assert the promises (exit code, no traceback, a located message)."""
    for name, content in case.files.items():
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if callable(content):
            content(path)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    argv = [a.replace("{tmp}", str(tmp)) for a in case.argv]
    code, _, err = run_cli(argv)
    assert "Traceback" not in err, f"{case.surface}/{case.name}: a traceback reached the user:\n{err[-3000:]}"
    assert code == case.code, f"{case.surface}/{case.name}: exit code {code}, expected {case.code}; stderr:\n{err[-2000:]}"
    message = case.message.replace("{tmp}", re.escape(str(tmp)))
    assert re.search(message, err), f"{case.surface}/{case.name}: the message does not match {message!r}:\n{err[-2000:]}"


def ids(cases: list[Bad]) -> list[str]:
    return [f"{c.surface}-{c.name}" for c in cases]
