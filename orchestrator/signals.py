"""SIGINT and SIGTERM in the command line's process: recorded where they land, acted on
where it is safe (docs/reliability.md, "Interruption and kills").

A handler that raises (Python's default for SIGINT: KeyboardInterrupt) lands wherever the
main thread is: in an FMU's Python code (pythonfmu reports it as a fatal "unknown error"),
half-way through a file, in an import. So:

* :class:`deferred` is a block in which SIGINT and SIGTERM only record themselves: the
  first signal goes to ``caught[0]`` of every open block (blocks nest: the master's run
  inside the command line's, the figures after it). The command line opens one on its first
  line (``python -m orchestrator``, ``python -m orchestrator.study``) and keeps it open
  until everything is written.
* Before a run has touched its results folder nothing needs finishing: there a repeated
  signal raises :class:`Interrupted` at once (the innermost block's ``on_repeat``), and the
  run checks :func:`pending` before it starts. :func:`commit` ends that phase: from then on
  every signal is deferred, so a complete run is never reported as not started.
* :class:`Watchdog` (the master's run) sees the signals as they arrive even while the main
  thread is inside an FMU call, through ``signal.set_wakeup_fd`` (written by the C-level
  handler; the Python handlers wait for the main thread): a call that has not returned
  :data:`FIRST_GRACE` s after the first signal or :data:`REPEAT_GRACE` s after a repeated one
  ends the run from the watchdog's thread (:meth:`orchestrator.master.Master._abort`).
* :func:`at_abort` registers what that exit must still remove (the results folder's lock,
  temporary folders): it leaves through ``os._exit``, past the interpreter's own clean-up.

Handlers can only be installed in the main thread; elsewhere the blocks record nothing.
"""
from __future__ import annotations

import os
import select
import signal
import socket
import sys
import threading
import time
from typing import Callable, List, Optional

SIGNALS = (signal.SIGINT, signal.SIGTERM)
FIRST_GRACE = 10.0     # s an FMU call may go on after the first signal before the run is ended
REPEAT_GRACE = 1.0     # s after a repeated signal (the run ends within 2 s of it, written)


class Interrupted(KeyboardInterrupt):
    """A repeated signal before the run started, or a signal found by :func:`check`."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signal = int(signum)


_open: List["deferred"] = []
_previous: dict = {}
_cleanups: List[Callable[[], None]] = []


def _handler(signum, frame):
    for block in _open:
        block.count += 1
        if block.caught[0] is None:
            block.caught[0] = signum
    inner = _open[-1] if _open else None
    if inner is not None and inner.count > 1 and inner.on_repeat is not None:
        inner.on_repeat(signum)


def _raise(signum: int) -> None:
    raise Interrupted(signum)


class deferred:
    """``with deferred() as caught:`` SIGINT and SIGTERM during the block only set
    ``caught[0]`` (the first one); ``on_repeat(signum)`` is called on each further signal
    while this is the innermost block (module docstring). ``raise_on_repeat`` is
    ``on_repeat`` = raise :class:`Interrupted`."""

    def __init__(self, on_repeat: Optional[Callable[[int], None]] = None, raise_on_repeat: bool = False):
        self.on_repeat = _raise if raise_on_repeat else on_repeat
        self.caught: List[Optional[int]] = [None]
        self.count = 0
        self.active = False

    def __enter__(self) -> List[Optional[int]]:
        global _previous
        if threading.current_thread() is threading.main_thread():
            if not _open:
                _previous = {s: signal.signal(s, _handler) for s in SIGNALS}
            _open.append(self)
            self.active = True
        return self.caught

    def __exit__(self, *exc) -> bool:
        if self.active:
            self.active = False
            _open.remove(self)
            if not _open:
                for s, old in _previous.items():
                    signal.signal(s, old if old is not None else signal.SIG_DFL)
        return False


def pending() -> Optional[int]:
    """The first signal any open block has recorded, or None."""
    return _open[0].caught[0] if _open else None


def check() -> None:
    """Raise :class:`Interrupted` if a signal is pending (a point before anything is written)."""
    sig = pending()
    if sig is not None:
        raise Interrupted(sig)


def commit() -> None:
    """From now on every signal is deferred (the run is about to write its folder)."""
    for block in _open:
        block.on_repeat = None


def at_abort(cleanup: Callable[[], None]) -> Callable[[], None]:
    """Register ``cleanup`` to run when the watchdog ends the process; returns it (to
    :func:`discard` later)."""
    _cleanups.append(cleanup)
    return cleanup


def discard(cleanup: Callable[[], None]) -> None:
    try:
        _cleanups.remove(cleanup)
    except ValueError:
        pass


def run_cleanups() -> None:
    for cleanup in reversed(list(_cleanups)):
        try:
            cleanup()
        except Exception:   # noqa: BLE001 - the process is ending: the rest must still run
            pass


def run_command(load: Callable[[], Callable[[], int]]) -> int:
    """A command line's whole life in one :class:`deferred` block (module docstring):
    ``load()`` imports the command and returns its main function, whose return value is
    the exit status. A signal before anything was written (a repeated one, or one found by
    :func:`check`) exits 128 + the signal with a one-line message; a signal the command
    deferred to its end makes the status 128 + the signal too (the command said what it
    completed)."""
    with deferred(raise_on_repeat=True) as caught:
        try:
            main = load()
            check()
            code = main()
        except Interrupted as exc:
            print(f"interrupted by {signal.Signals(exc.signal).name} before anything was written; "
                  f"nothing was done", file=sys.stderr)
            return 128 + exc.signal
    if caught[0] is not None and not (isinstance(code, int) and code >= 128):
        return 128 + caught[0]
    return code


class Watchdog:
    """Sees SIGINT and SIGTERM from a thread of its own (module docstring) and calls
    ``fire(signum, repeated)`` when the main thread has not stopped in time: ``done()``
    tells it the run has ended its stepping. Only in the main thread (else inactive)."""

    def __init__(self, fire: Callable[[int, bool], None], first_grace: float = FIRST_GRACE,
                 repeat_grace: float = REPEAT_GRACE):
        self.fire, self.first_grace, self.repeat_grace = fire, first_grace, repeat_grace
        self._stop = threading.Event()
        self._thread = None
        self._old_fd = None
        if threading.current_thread() is not threading.main_thread():
            return
        self._read, self._write = socket.socketpair()
        self._read.setblocking(False)
        self._write.setblocking(False)
        try:
            self._old_fd = signal.set_wakeup_fd(self._write.fileno(), warn_on_full_buffer=False)
        except (ValueError, OSError):
            self._read.close()
            self._write.close()
            return
        self._thread = threading.Thread(target=self._watch, name="wave-nmpc-signal-watchdog", daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        count, first, deadline = 0, None, None
        while not self._stop.is_set():
            ready, _, _ = select.select([self._read], [], [], 0.1)
            if ready:
                try:
                    data = self._read.recv(64)
                except OSError:
                    data = b""
                for b in data:
                    if b in SIGNALS:
                        count += 1
                        first = first or b
                        deadline = time.monotonic() + (self.repeat_grace if count > 1 else self.first_grace)
            if deadline is not None and time.monotonic() >= deadline and not self._stop.is_set():
                self.fire(first, count > 1)
                deadline = time.monotonic() + self.repeat_grace    # fire returned: not ended yet

    def stop(self) -> None:
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join()
        self._thread = None
        try:
            signal.set_wakeup_fd(self._old_fd if self._old_fd is not None else -1)
        except (ValueError, OSError):
            pass
        self._read.close()
        self._write.close()
