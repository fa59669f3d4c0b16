"""Interrupts (SIGINT, SIGTERM): stop promptly, and never record an interrupt as a result.

CasADi polls Python's signal handlers while CVODES or a rootfinder runs. When a
handler raises, CasADi does not pass the exception on: the call fails as a
solver failure. Measured with CasADi 3.8.2: a SIGINT during a KINSOL solve
makes the rootfinder raise ``RuntimeError(... "KIN_LSETUP_FAIL" ...)`` and
print ``rhs failed: KeyboardInterrupt`` on stderr; a SIGINT during a plain
CVODES call raises a RuntimeError whose text ends in ``KeyboardInterrupt``.
Caught as a failed solve, the interrupt would become "no gait found".

Two pieces prevent that:

* :func:`handle_signals` (used by the command line) installs handlers for
  SIGINT and SIGTERM that remember the signal and raise :class:`Interrupted`;
* :func:`check_interrupted` is called where a CasADi call ends
  (:func:`hipslip_casadi.quiet.captured_stderr` wraps every one of them):
  if a signal arrived during the call, or CasADi's text names a
  ``KeyboardInterrupt``, it raises :class:`Interrupted` instead of letting
  the failure be reported as a result.

Without :func:`handle_signals` (library use), SIGINT keeps Python's default
handler and is still recognised from CasADi's text.

:func:`deferred` holds a signal (remembered, raised by the next
:func:`check_interrupted`) during bookkeeping that must not be cut in half,
such as putting back the file descriptor 2 that :func:`~hipslip_casadi.quiet.captured_stderr`
redirected: a second Ctrl-C there would otherwise leave stderr pointing into a
temporary file and the command's last line unseen.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Optional

__all__ = ["Interrupted", "handle_signals", "check_interrupted", "deferred", "exit_code"]

#: Signals handled by :func:`handle_signals`.
SIGNALS = (signal.SIGINT, signal.SIGTERM)

# the signal received while handle_signals() is active and not yet raised past a CasADi call
_pending: Optional[int] = None
# depth of deferred() blocks: the handler only records a signal while it is > 0
_deferring = 0


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal (SIGINT or SIGTERM); nothing was recorded as a result.

    A :class:`KeyboardInterrupt`, so code that stops on Ctrl-C stops on it too.

    Attributes
    ----------
    signum : int
        The signal number.
    """

    def __init__(self, signum: int = signal.SIGINT) -> None:
        self.signum = int(signum)
        super().__init__(f"interrupted by {signal.Signals(self.signum).name}")


def exit_code(err: KeyboardInterrupt) -> int:
    """The shell's exit code for an interrupt: 128 + the signal number (130 SIGINT, 143 SIGTERM).

    Parameters
    ----------
    err : KeyboardInterrupt
        The interrupt; an :class:`Interrupted` carries its signal, any other KeyboardInterrupt is SIGINT.
    """
    return 128 + (err.signum if isinstance(err, Interrupted) else int(signal.SIGINT))


def _handler(signum: int, frame: Optional[FrameType]) -> None:
    global _pending
    _pending = signum
    if not _deferring:
        raise Interrupted(signum)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM during the block: a signal is only recorded, never raised inside it.

    The block must be short bookkeeping. It does not raise on exit: the caller
    calls :func:`check_interrupted` afterwards (as
    :func:`hipslip_casadi.quiet.captured_stderr` does), so that a deferred
    signal is raised where the caller is ready for it.
    """
    global _deferring
    _deferring += 1
    try:
        yield
    finally:
        _deferring -= 1


@contextlib.contextmanager
def handle_signals() -> Iterator[None]:
    """Turn SIGINT and SIGTERM into :class:`Interrupted` while the block runs (main thread only).

    The previous handlers are restored afterwards. In another thread this does nothing.
    """
    global _pending
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in SIGNALS}
    previous_hook = sys.unraisablehook
    _pending = None
    sys.unraisablehook = _unraisable_hook(previous_hook)
    for s in SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        sys.unraisablehook = previous_hook
        _pending = None


def _unraisable_hook(previous):
    """``sys.unraisablehook`` while :func:`handle_signals` is active.

    A signal whose handler runs inside a ``__del__`` or a weakref callback (the
    garbage collector runs them between any two statements) raises
    :class:`Interrupted` where Python cannot pass it on: it would be printed as
    "Exception ignored in ..." and dropped. The signal is still pending, so the
    next :func:`check_interrupted` raises it where it can be handled; only
    that printout is left out. Every other unraisable exception goes to ``previous``.
    """
    def hook(unraisable):
        if isinstance(unraisable.exc_value, Interrupted) and _pending is not None:
            return
        previous(unraisable)
    return hook


def check_interrupted(text: str = "") -> None:
    """Raise :class:`Interrupted` if a signal arrived during the CasADi call that just ended.

    Parameters
    ----------
    text : str
        What CasADi raised or printed; a ``KeyboardInterrupt`` named there
        counts as SIGINT (Python's default handler ran inside CasADi).
    """
    global _pending
    if _pending is not None:
        signum, _pending = _pending, None
        raise Interrupted(signum)
    if "KeyboardInterrupt" in text:
        raise Interrupted(signal.SIGINT)
