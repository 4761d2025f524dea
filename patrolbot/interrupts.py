"""Signals that raise, held back while a short critical section runs on the main thread.

The CLI turns SIGINT into KeyboardInterrupt and SIGTERM into its Terminated, raised from a
Python signal handler. Python runs that handler in the main thread between any two bytecodes,
whichever OS thread the kernel delivered the signal to; so blocking the signal in the main
thread (pthread_sigmask) does not hold it back once other threads exist (the driver's I/O
thread, Zenoh's). A section that must not stop half-way (the MCAP writer adding a record)
runs inside `held()`; a handler that goes through `raise_or_defer` then keeps the exception
and `held()` raises it when the section ends, microseconds later.

Only handlers that call `raise_or_defer` are deferred (the CLI installs such handlers); a
library user's own handlers are not affected.
"""

from __future__ import annotations

import threading
from types import TracebackType

_depth = 0  # nesting of held() on the main thread
_pending: BaseException | None = None


def raise_or_defer(exc: BaseException) -> None:
    """From a signal handler: raise `exc` now, or when the current held() section ends."""
    global _pending
    if _depth:
        if _pending is None:  # a second signal during the section adds nothing
            _pending = exc
        return
    raise exc


class _Held:
    """The context manager `held()` returns (a class, not a generator: the MCAP writer enters it
    once per control cycle, and this costs a fraction of contextlib's)."""

    __slots__ = ("_counted",)

    def __enter__(self) -> None:
        global _depth
        # Python runs signal handlers only in the main thread: elsewhere there is nothing to hold.
        self._counted = threading.current_thread() is threading.main_thread()
        if self._counted:
            _depth += 1

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        global _depth, _pending
        if not self._counted:
            return
        _depth -= 1
        if _depth == 0 and _pending is not None:
            pending, _pending = _pending, None
            raise pending


def held() -> _Held:
    """Run the block without a signal handler raising inside it (main thread; a no-op elsewhere,
    where Python never runs signal handlers)."""
    return _Held()
