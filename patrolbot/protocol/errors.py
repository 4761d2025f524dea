"""The protocol package's two errors, after h11's split between the peer's fault and ours.

* `ProtocolError` (a ValueError): bytes that are not ARCOS, or values that cannot be encoded
  as ARCOS. Bad input: a caller may report it in one line and carry on.
* `LocalProtocolError`: this side broke the protocol's rules -- a session method called in a
  state that does not allow it (``send`` before the handshake finished, ``step`` outside
  lockstep, ...), or a server packet of a reserved type. That is a bug in the caller, never bad
  input, so it is deliberately *not* a ValueError: code that turns ValueErrors into one-line
  "rejected" messages must not swallow it.
"""

from __future__ import annotations


class ProtocolError(ValueError):
    """A packet or command body that cannot be decoded (or encoded) as ARCOS."""


class LocalProtocolError(RuntimeError):
    """Our own side tried something the protocol does not allow in the current state."""
