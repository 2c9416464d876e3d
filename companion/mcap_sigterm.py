"""SIGTERM for McapLog (companion/mcaplog.py): finish every open log, then die of the signal.

Python's default action for SIGTERM ends the process at once and leaves an unfinished file
(docs/clients.md section 2). :func:`install_sigterm_handler` replaces that default action by
one that closes every open log and then lets the signal terminate the process.
"""

from __future__ import annotations

import os
import signal
import threading
import weakref
from typing import Any

#: the logs open in this process (McapLog adds itself when opened, removes itself when closed)
OPEN_LOGS: "weakref.WeakSet[Any]" = weakref.WeakSet()
_handler_installed = False


def _on_sigterm(signum, frame) -> None:
    for log in list(OPEN_LOGS):
        if log._busy:  # interrupted inside a write: that write finishes the log
            log._term_pending = True
        else:
            log.close()
    if not any(log._term_pending for log in list(OPEN_LOGS)):
        die(signum)


def die(signum: int) -> None:
    """Terminate the process by ``signum`` with its default action."""
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def install_sigterm_handler() -> bool:
    """Finish open logs on SIGTERM (Python's default action leaves an unfinished file). Only
    in the main thread, and only over the default action: an application with its own handler
    should call ``McapLog.close`` from it. Returns whether the handler is in place."""
    global _handler_installed
    if _handler_installed:
        return True
    if threading.current_thread() is not threading.main_thread():
        return False
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return False
    signal.signal(signal.SIGTERM, _on_sigterm)
    _handler_installed = True
    return True
