"""Where compiled (numba) functions are cached on disk.

numba keys a cached function on its own source file only, so a change in a function it
calls from another module would reuse a stale binary. The cache folder is therefore named
after a hash of the whole package's source: any edit starts a fresh cache.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def source_fingerprint() -> str:
    """Return a short hash of every ``.py`` file of the package (path and content)."""
    digest = hashlib.sha256()
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        digest.update(str(path.relative_to(PACKAGE_DIR)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_root() -> Path:
    """Return the agcctl cache folder (not created).

    ``$AGCCTL_CACHE``, else ``$XDG_CACHE_HOME/agcctl``, else ``~/.cache/agcctl``.
    """
    return Path(os.environ.get("AGCCTL_CACHE")
                or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "agcctl")


def configure_jit_cache() -> None:
    """Point numba's cache at ``$AGCCTL_CACHE/numba-<fingerprint>`` unless NUMBA_CACHE_DIR is set.

    ``AGCCTL_CACHE`` defaults to ``$XDG_CACHE_HOME/agcctl`` (``~/.cache/agcctl``).
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    import numba.core.config

    numba.core.config.CACHE_DIR = str(cache_root() / f"numba-{source_fingerprint()}")
