"""The compiled kernels on disk, discarded when any engine source changes.

numba's cache (``cache=True``) checks only the file that defines a kernel, not the files whose
functions the kernel inlines: after a change to ``kernel.py`` alone, the exponential kernel of
``exponential.py`` would load, unchanged, the code compiled from the old right-hand side (and
with a changed record layout, write garbage).  So the digest of every engine source is kept
beside the cache, and when it differs the engine's cache files are removed before any kernel is
loaded: the next call compiles them afresh (``make kernels`` does that once).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

ENGINE = Path(__file__).parent
# The kernels' record rows are generated from the channel list (``layout.RECORD_ROWS``).
CHANNELS = ENGINE.parent / "scenario" / "channels.py"
STAMP = "engine-sources.sha256"


def sources_digest() -> str:
    """SHA-256 over the names and contents of the engine's Python files and the channel list."""
    digest = hashlib.sha256()
    for path in sorted(ENGINE.glob("*.py")) + [CHANNELS]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def discard_stale_kernels(cache_dir: Path) -> bool:
    """Remove the engine's compiled kernels from ``cache_dir`` unless they were compiled from the
    sources as they are; returns whether anything was discarded.  Never raises for a cache it
    cannot read or write (numba then compiles in memory)."""
    modules = {path.stem for path in ENGINE.glob("*.py")}
    stamp = cache_dir / STAMP
    digest = sources_digest()
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    discarded = False
    try:
        for path in cache_dir.iterdir():
            if path.suffix in (".nbi", ".nbc") and path.name.split(".", 1)[0] in modules:
                path.unlink(missing_ok=True)
                discarded = True
        stamp.write_text(digest)
    except OSError:
        pass
    return discarded


def engine_cache_dir(kernel) -> Path:
    """Where numba keeps the engine's kernels, as ``kernel`` (any of the engine's cached
    dispatchers) locates it: ``__pycache__`` beside the sources, or below ``NUMBA_CACHE_DIR``
    (numba's locator; private, hence the fallback)."""
    try:
        return Path(kernel._cache._cache_path)
    except AttributeError:
        return ENGINE / "__pycache__"


_checked = False


def discard_once(kernel) -> None:
    """:func:`discard_stale_kernels` once per process, called by the first module of kernels to be
    imported (``shapes``, which ``kernel`` and ``model`` import, and ``decimation``) right after
    its first definition: before any kernel can be called, hence loaded from the cache."""
    global _checked
    if not _checked:
        _checked = True
        discard_stale_kernels(engine_cache_dir(kernel))
