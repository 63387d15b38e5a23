"""Progress of long runs: a ``tqdm`` bar on a terminal, plain lines elsewhere.

* :func:`progress_bar` — a ``tqdm`` bar when the ``qpik[experiments]`` extra is installed,
  else a :class:`NoProgress` (the simulator's per-step bar);
* :class:`Progress` — the items of a long run (the experiments of ``qpik reproduce``, the
  methods of ``qpik run``, one experiment's tasks). On a terminal (``stream.isatty()``) a
  ``tqdm`` bar over the items; otherwise (CI, ``nohup``, ``| tee``) one line per item as it
  starts and as it ends, with the elapsed time, and while an item runs a heartbeat line when
  :data:`HEARTBEAT` seconds have passed without a line; ``quiet`` silences both.

Work deep in a run reports how far it is with :func:`tasks` (``done`` of ``total``), which goes
to the innermost active :class:`Progress` (the bar's postfix, or the heartbeat line).
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any, TextIO

#: seconds without a line after which a heartbeat line is written (non-terminal output)
HEARTBEAT = 30.0


class NoProgress:
    """The part of ``tqdm``'s interface the simulator uses, doing nothing."""

    def __enter__(self) -> NoProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def update(self, n: int = 1) -> None:
        """Ignore ``n`` steps."""

    def set_postfix_str(self, text: str) -> None:
        """Ignore ``text``."""

    def close(self) -> None:
        """Nothing to close."""


def progress_bar(**options: Any) -> Any:
    """``tqdm(**options)``, or a :class:`NoProgress` when tqdm is not installed."""
    try:
        from tqdm import tqdm
    except ImportError:
        return NoProgress()
    return tqdm(**options)


def elapsed(seconds: float) -> str:
    """``12.3 s``, ``4 min 05 s`` or ``1 h 02 min``."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    m, s = divmod(int(seconds), 60)
    if m < 60:
        return f"{m} min {s:02d} s"
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min"


_ACTIVE: list[Progress] = []


def tasks(done: int, total: int) -> None:
    """Report ``done`` of ``total`` tasks of the current item to the innermost
    :class:`Progress` (nothing when none is active)."""
    if _ACTIVE:
        _ACTIVE[-1].detail(f"{done}/{total} tasks")


class Progress:
    """Progress over the items of a long run (module doc).

    Parameters
    ----------
    prog : str
        Prefix of every line (the command, e.g. ``qpik reproduce``).
    total : int
        Number of items.
    quiet : bool
        Write nothing.
    stream : text stream, optional
        Where to write (default ``sys.stderr``).
    bar : bool
        On a terminal, draw a bar over the items (``False``: nothing on a terminal, e.g. when
        each item draws its own bar).
    heartbeat : float, optional
        Seconds without a line before a heartbeat line (default :data:`HEARTBEAT`).
    """

    def __init__(
        self,
        prog: str,
        total: int,
        *,
        quiet: bool = False,
        stream: TextIO | None = None,
        bar: bool = True,
        heartbeat: float | None = None,
    ) -> None:
        self.prog, self.total = prog, total
        self.stream = sys.stderr if stream is None else stream
        tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.mode = "off" if quiet else ("bar" if tty else "lines")
        if self.mode == "bar" and not bar:
            self.mode = "off"
        self.heartbeat = HEARTBEAT if heartbeat is None else heartbeat
        self._bar: Any = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._item: str | None = None
        self._detail = ""
        self._index = 0
        self._t0 = self._t_item = self._t_line = time.perf_counter()

    def __enter__(self) -> Progress:
        self._t0 = self._t_line = time.perf_counter()
        if self.mode == "bar":
            self._bar = progress_bar(
                total=self.total, desc=self.prog, unit="item", leave=True, file=self.stream
            )
        elif self.mode == "lines":
            self._thread = threading.Thread(target=self._beat, daemon=True)
            self._thread.start()
        _ACTIVE.append(self)
        return self

    def __exit__(self, *exc: object) -> None:
        if self in _ACTIVE:
            _ACTIVE.remove(self)
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self._bar is not None:
            self._bar.close()

    def _line(self, text: str) -> None:
        with self._lock:
            print(f"{self.prog}: {text}", file=self.stream, flush=True)
            self._t_line = time.perf_counter()

    def start(self, item: str) -> None:
        """Item ``item`` starts."""
        self._index += 1
        self._item, self._detail = item, ""
        self._t_item = time.perf_counter()
        if self.mode == "lines":
            self._line(f"{item} started ({self._index}/{self.total})")
        elif self.mode == "bar":
            self._bar.set_postfix_str(item)

    def end(self, item: str, status: str = "done") -> None:
        """Item ``item`` ended with ``status`` (``done``, ``failed``, ``skipped``...)."""
        took = elapsed(time.perf_counter() - self._t_item)
        self._item = None
        if self.mode == "lines":
            total = elapsed(time.perf_counter() - self._t0)
            self._line(f"{item} {status} in {took} ({self._index}/{self.total}, {total} in all)")
        elif self.mode == "bar":
            self._bar.update(1)

    def detail(self, text: str) -> None:
        """How far the current item is (e.g. ``12/48 tasks``): the bar's postfix, or the next
        heartbeat line."""
        self._detail = text
        if self.mode == "bar" and self._item is not None:
            self._bar.set_postfix_str(f"{self._item} {text}")

    def _beat(self) -> None:
        while not self._stop.wait(min(self.heartbeat, 1.0)):
            now = time.perf_counter()
            if self._item is None or now - self._t_line < self.heartbeat:
                continue
            more = f", {self._detail}" if self._detail else ""
            self._line(f"{self._item} running for {elapsed(now - self._t_item)}{more}")
