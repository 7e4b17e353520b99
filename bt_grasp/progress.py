"""One progress display for every long job (bench, fault soak, data sets, training): count, rate, time left and the job's figures.

Built on tqdm.  A :class:`Progress` counts units of work (attempts, runs,
images, epochs) towards a total, starting where a resumed job already is,
and shows after them the job's own figures (successes so far, records made,
the last epoch's loss), set with each :meth:`Progress.update`.

Where it writes decides how:

* **a terminal**: one bar redrawn in place (at most twice a second),
  ``bench: 42%|████▏     | 50/120 [01:02<01:30,  1.24s/attempt, 38 succeeded]``,
  ended with a newline when the job ends or is interrupted, so the next line
  (the summary, or ``bt-grasp: interrupted``) starts clean;
* **anything else** (a pipe, a CI log, a file): whole lines that do not flood
  the log, ``bench: 50/120 attempts (42%), 01:02 elapsed, 01:30 left at
  1.24s/attempt, 38 succeeded``: one at the start, one at each tenth of the
  total, one at least every ``interval`` seconds (default a minute) between
  them, and the last when it closes (also on an interrupt: where it stopped).

Rates and times are wall-clock, averaged over this run (a resumed job's
earlier work counts in the total, not in the rate).  ``stream=None`` shows
nothing.  The job's own output lines go through :meth:`Progress.note`, so a
bar on the same terminal is not torn.
"""

from __future__ import annotations

import math
import time
from types import TracebackType
from typing import Any, TextIO

from tqdm import tqdm

#: Seconds between two lines at most, where the display writes whole lines (not a terminal) and no tenth of the total is reached.
LINE_INTERVAL_S = 60.0
#: Seconds between two redraws of a bar on a terminal at least.
REDRAW_INTERVAL_S = 0.5
#: The line written where the stream is not a terminal (tqdm's ``bar_format`` fields; the postfix brings its own ", ").
LINE_FORMAT = "{desc}: {n_fmt}/{total_fmt} {unit}s ({percentage:.0f}%), {elapsed} elapsed, {remaining} left at {rate_fmt}{postfix}"


class _Bar(tqdm):  # type: ignore[type-arg]
    """tqdm without its monitor thread: a bar is redrawn when it is updated, nothing runs beside the job."""

    monitor_interval = 0


class _LineBar(_Bar):
    """A tqdm whose display is one whole line per call (for logs); it never clears or rewrites a line."""

    def display(self, msg: str | None = None, pos: int | None = None) -> bool:
        if msg is not None:  # tqdm's clearing of the line ("") has no place in a log
            return False
        self.fp.write(str(self) + "\n")
        self.fp.flush()
        return True

    def clear(self, nolock: bool = False) -> None:
        return None


def is_terminal(stream: Any) -> bool:
    """Whether ``stream`` is a terminal (an object without ``isatty``, or a closed one, is not)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """The progress of one job on ``stream`` (see the module's description); a context manager that closes it.

    Args:
        total: units of work in the whole job (a resumed job's done ones included).
        desc: what the job is, first on the line (``bench``, ``dataset detection``, ``train ggcnn``).
        unit: one unit of work, singular (``attempt``, ``image``, ``epoch``); lines add an "s" after the count.
        stream: where it goes (usually ``sys.stderr``); None: nowhere.
        initial: units already done when the job starts (a resumed bench's journal).
        figures: the job's figures at the start (those of the done units).
        interval: seconds between two lines at most, where ``stream`` is not a terminal.

    Raises:
        ValueError: a negative total, or ``initial`` outside 0..``total``.
    """

    def __init__(self, total: int, desc: str, unit: str, stream: TextIO | None, initial: int = 0, figures: str = "",
                 interval: float = LINE_INTERVAL_S):
        if total < 0 or not 0 <= initial <= total:
            raise ValueError(f"progress of {initial} of {total} {unit}s: the total must be at least 0 and what is done within it")
        self.total, self.interval = total, interval
        self.lines = stream is not None and not is_terminal(stream)
        common: dict[str, Any] = {"total": total, "initial": initial, "desc": desc, "unit": unit, "file": stream, "smoothing": 0.0,
                                  "postfix": figures or None, "disable": stream is None}
        if self.lines:
            self._bar: tqdm[Any] = _LineBar(**common, bar_format=LINE_FORMAT, leave=False, mininterval=math.inf, miniters=1)
        else:
            self._bar = _Bar(**common, mininterval=REDRAW_INTERVAL_S, dynamic_ncols=True, leave=True)
        self._line_n, self._line_t = initial, time.monotonic()  # the count and the time of the last line written

    @property
    def n(self) -> int:
        """Units done (the initial ones included)."""
        return int(self._bar.n)

    @property
    def figures(self) -> str:
        """The job's figures as last set."""
        return str(self._bar.postfix or "")

    def text(self) -> str:
        """The display as it would be written now (a terminal's bar, or a log's line)."""
        return str(self._bar)

    def update(self, n: int = 1, figures: str | None = None) -> None:
        """``n`` more units done; ``figures``: the job's figures now (None: as they were)."""
        if figures is not None:
            self._bar.set_postfix_str(figures, refresh=False)
        self._bar.update(n)
        if self.lines and self._line_due():
            self._write_line()

    def _line_due(self) -> bool:
        step = max(math.ceil(self.total / 10), 1)
        return self.n >= self.total or self.n // step > self._line_n // step or time.monotonic() - self._line_t >= self.interval

    def _write_line(self) -> None:
        self._bar.refresh()
        self._line_n, self._line_t = self.n, time.monotonic()

    def note(self, text: str, file: TextIO) -> None:
        """Write the line ``text`` to ``file`` (the job's own output) without tearing a bar drawn on the same terminal."""
        if not self.lines and not self._bar.disable:
            self._bar.clear()
        file.write(text + "\n")
        file.flush()
        if not self.lines and not self._bar.disable:
            self._bar.refresh()

    def close(self) -> None:
        """End the display: a bar's last state and a newline, or a log's last line (when something changed since the last one)."""
        if self._bar.disable:
            return
        if self.lines and self.n != self._line_n:
            self._write_line()
        self._bar.close()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None) -> None:
        self.close()
