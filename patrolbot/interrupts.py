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
from collections.abc import Iterator
from contextlib import contextmanager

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


@contextmanager
def held() -> Iterator[None]:
    """Run the block without a signal handler raising inside it (main thread; a no-op elsewhere,
    where Python never runs signal handlers)."""
    global _depth, _pending
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0 and _pending is not None:
            exc, _pending = _pending, None
            raise exc
