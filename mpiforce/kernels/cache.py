"""The numba cache policy: a cache that cannot be stale.

numba's cache (``@njit(cache=True)``) checks each compiled function against
its own source file only.  ``run_sweeps`` (``sweeps.py``) carries the
machine code of the moves it calls from other files, so after an edit to
``coordinate.py`` or ``linalg.py`` numba would load the old ``run_sweeps``
from its cache and run the old kernels (a known numba limitation).

So every kernel is cached in a directory named after the package version
and a hash of the source of every module of this package
(``mpiforce-VERSION-HASH``): any edit to any kernel file gives a new
directory, where everything is compiled afresh.  The directories live
under ``$NUMBA_CACHE_DIR`` when it is set, else under
``$XDG_CACHE_HOME/mpiforce/numba`` (``~/.cache/mpiforce/numba``); an old
one is never read again and may be deleted at any time.  If none of these
can be written, a directory in the system's temporary directory is used.

numba fixes a function's cache directory when its ``@njit`` decorator runs,
so :func:`keyed_cache` is entered by ``mpiforce/kernels/__init__.py``
around the imports of the kernel modules, before anything is compiled; it
restores numba's setting afterwards, so other numba code in the process is
not affected.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from ..version import __version__

KERNELS = Path(__file__).parent


def source_hash(directory: Path = KERNELS) -> str:
    """A hash of every ``*.py`` file of ``directory`` (names and bytes), 16 hex digits."""
    h = hashlib.sha256()
    for path in sorted(Path(directory).glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def cache_base() -> Path:
    """Where the keyed directories live: ``$NUMBA_CACHE_DIR``, else the user's cache directory."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(xdg) / "mpiforce" / "numba"


def keyed_cache_dir() -> Path:
    """The cache directory of this version and these kernel sources."""
    return cache_base() / f"mpiforce-{__version__}-{source_hash()}"


def _writable(directory: Path) -> bool:
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(directory, os.W_OK | os.X_OK)


@contextmanager
def keyed_cache():
    """Within the block, numba caches every ``@njit(cache=True)`` function in :func:`keyed_cache_dir`.

    Yields
    ------
    pathlib.Path
        The directory used (a temporary one if the keyed directory cannot be written).
    """
    from numba.core import config
    directory = keyed_cache_dir()
    if not _writable(directory):
        directory = Path(tempfile.gettempdir()) / f"mpiforce-numba-{os.getuid()}" / directory.name
        if not _writable(directory):
            directory = Path(tempfile.mkdtemp(prefix="mpiforce-numba-"))
    previous = config.CACHE_DIR
    config.CACHE_DIR = str(directory)
    try:
        yield directory
    finally:
        config.CACHE_DIR = previous
