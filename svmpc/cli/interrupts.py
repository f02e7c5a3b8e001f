"""SIGINT and SIGTERM: unwind cleanly (temporary files removed), one line on stderr, exit 130 or 143.

Both signals raise :class:`Interrupted` in the main thread.  It derives from
BaseException, so no ``except Exception`` swallows it, and every ``finally``
runs on the way out: :func:`svmpc.atomic_files.write_atomically` removes its
temporary file.  The exit status is 128 + the signal number (130 for SIGINT,
143 for SIGTERM), as shells report a process killed by that signal.
"""

from __future__ import annotations

import signal
import sys
from typing import Callable

HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """A handled signal arrived; ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _raise_interrupted(signum: int, frame: object) -> None:
    raise Interrupted(signum)


def run_interruptibly(body: Callable[[], object]) -> object:
    """Run ``body`` with SIGINT/SIGTERM turned into :class:`Interrupted`; on one, report it and exit."""
    previous = {signum: signal.signal(signum, _raise_interrupted) for signum in HANDLED_SIGNALS}
    try:
        return body()
    except (Interrupted, KeyboardInterrupt) as exc:
        signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
        for handled in HANDLED_SIGNALS:  # a second signal during the exit must not print a traceback
            signal.signal(handled, signal.SIG_IGN)
        print(f"svmpc: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
        sys.exit(128 + signum)
    finally:
        for signum, handler in previous.items():
            try:
                signal.signal(signum, handler)
            except (TypeError, ValueError):
                pass
