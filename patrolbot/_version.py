"""The package version, in a module of its own so that any layer may read it.

The one version source is pyproject.toml; this reads it from the installed package's metadata.
"""

from importlib import metadata

try:
    __version__ = metadata.version("patrolbot")
except metadata.PackageNotFoundError:  # a source tree on sys.path that was never installed
    __version__ = "0+unknown"
