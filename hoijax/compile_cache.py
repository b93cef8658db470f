"""JAX's persistent compilation cache, pointed at data/cache/jax/ (or $HOIJAX_JAX_CACHE; "off" disables it).

An MJX env step takes about two minutes to compile on XLA:CPU (the scene's collision code is ~36k lines of
StableHLO) and loads from this cache in a few seconds, so a second test run, CLI call or training resume on
the same machine skips the compile. The cache key holds the program, the backend and the XLA flags, so a
changed program or flag compiles anew; stale entries are only disk space (delete the folder at will).
"""

from __future__ import annotations

import os
from pathlib import Path

DEFAULT_DIR = Path(__file__).resolve().parents[1] / "data" / "cache" / "jax"
OFF = ("off", "0", "none", "")
MAX_BYTES = 4 << 30  # least recently used entries go past this; it also turns on jax's file lock


def enable_compilation_cache(path: str | Path | None = None, min_compile_secs: float = 1.0) -> Path | None:
    """Point jax's persistent cache at path (else $HOIJAX_JAX_CACHE, else data/cache/jax); None if turned off."""
    chosen = path if path is not None else os.environ.get("HOIJAX_JAX_CACHE", str(DEFAULT_DIR))
    if str(chosen).strip().lower() in OFF:
        return None
    import jax

    folder = Path(chosen).expanduser().resolve()
    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_secs))
    try:  # with a size bound jax locks the folder, so parallel writers (xdist workers) never read half a file
        import filelock  # noqa: F401

        jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    except ImportError:
        pass
    return folder
