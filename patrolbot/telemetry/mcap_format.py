"""What the MCAP writer and the salvage of a crashed log agree on: file naming, chunking, library tag."""

from __future__ import annotations

from .._version import __version__

CHUNK_LIMIT = 64 * 1024  # uncompressed bytes per chunk, at most: a crash loses ~4 s of telemetry
LIBRARY = f"patrolbot {__version__}"
ACTIVE_SUFFIX = ".active"  # FILE.mcap.active while written, renamed to FILE.mcap once finished
