"""Where numba keeps the engine's compiled kernels.

numba invalidates a cached function when its own file changes, not when a function it calls
from another file does; a kernel could then run stale code after an edit or an upgrade. So
the cache folder is named after a hash of all the engine's sources: any change to any of
them compiles afresh. A user's NUMBA_CACHE_DIR is respected.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path


def configure() -> None:
    import numba

    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    digest = hashlib.sha256()
    for source in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    folder = root / "zbgym" / f"numba-{digest.hexdigest()[:16]}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # unwritable home: numba's default (next to the sources) still works
    numba.config.CACHE_DIR = str(folder)
