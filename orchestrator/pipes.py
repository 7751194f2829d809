"""The command lines' exit when their reader goes away (``python -m orchestrator describe
DSWP | head``): quietly, with status 128 + SIGPIPE = 141 as a shell tool killed by SIGPIPE.

Python ignores SIGPIPE and raises BrokenPipeError from the write instead, so without this a
closed pipe ends in a traceback, and a second one when the interpreter flushes stdout at
exit. The process is not let die by the signal itself (``signal(SIGPIPE, SIG_DFL)``): a
study's Dask sockets would kill it on any closed connection, and the FMUs' exit path
(:mod:`components.fmi.teardown`) and the removal of their extraction folders would be
skipped. Used by every ``__main__`` of the project (orchestrator, orchestrator.study,
orchestrator.report, fmus).
"""
from __future__ import annotations

import os
import select
import signal
import sys
from typing import Callable, Optional, Union

EXIT_CLOSED_PIPE = 128 + getattr(signal, "SIGPIPE", 13)


def _reader_gone(stream) -> bool:
    """True when ``stream`` is a pipe or socket whose reading end is closed (poll reports an
    error or a hang-up on the writing end): the BrokenPipeError came from our output, not from
    some other connection of the program."""
    try:
        poller = select.poll()
        poller.register(stream.fileno(), select.POLLOUT)
        return any(events & (select.POLLERR | select.POLLHUP) for _, events in poller.poll(0))
    except (AttributeError, OSError, ValueError):   # no poll (Windows), no file descriptor
        return True


def _silence(stream) -> None:
    """Point the stream's descriptor at /dev/null, so that the flush at exit writes nowhere."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)
    except (AttributeError, OSError, ValueError):
        pass


def run_main(main: Callable[[], Optional[Union[int, str]]]) -> Optional[Union[int, str]]:
    """``main()``'s exit status (also an argparse exit: ``--help``, a usage error), or
    :data:`EXIT_CLOSED_PIPE` when stdout's reader went away while it wrote; for
    ``sys.exit(run_main(main))``."""
    try:
        try:
            status = main()
        except SystemExit as exc:
            status = exc.code
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        broken = [s for s in (sys.stdout, sys.stderr) if _reader_gone(s)]
        if sys.stdout not in broken:
            raise
        for stream in broken:
            _silence(stream)
        return EXIT_CLOSED_PIPE
