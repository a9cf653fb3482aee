"""numba.njit with the package's settings, and the stamp that keeps numba's disk cache honest.

Kept apart from the package's ``__init__`` (thread and switch logic, which
compiled code does not depend on), so that editing that does not make the
cache stale.
"""

from __future__ import annotations


#: Every source file compiled code is built from: the kernel modules of this
#: package and the model functions they compile (:mod:`.physics`).  numba keys
#: its on-disk cache on the file of each function alone, but a cached kernel
#: has its callees compiled into it; so every cache entry made by :func:`jit`
#: is stamped with the digest of all of these (:func:`sources_digest`), and an
#: edit of any one makes the whole cache stale.  tests/test_compiled.py checks that every compiled
#: function comes from one of these files.
def source_files():
    from pathlib import Path

    here = Path(__file__).resolve().parent
    model = here.parent.parent / "model"
    return ([here / f"{name}.py" for name in KERNEL_MODULES]
            + [model / f"{name}.py" for name in ("constitutive", "equations", "ops")])


#: The modules of this package that define compiled functions (and this one, their settings).
KERNEL_MODULES = ("_jit", "band", "box", "newton", "ops", "physics", "scan")


_digest = []


def sources_digest() -> str:
    if not _digest:
        import hashlib

        h = hashlib.sha256()
        for path in source_files():
            h.update(path.name.encode() + b"\0" + path.read_bytes())
        _digest.append(h.hexdigest())
    return _digest[0]


#: Every dispatcher :func:`jit` made (for the test above).
dispatchers = []


def _stamp(dispatcher):
    """Make the dispatcher's cache fresh only for today's :func:`sources_digest`.

    numba's cache index stores a stamp of the function's own source file and
    ignores entries whose stamp differs; this replaces that stamp.  (It reaches
    into numba's caching internals; if they move, the function compiles
    uncached — slow, never stale.)
    """
    try:
        cache_file = dispatcher._cache._cache_file
        cache_file._source_stamp  # noqa: B018  (is it still there?)
        cache_file._source_stamp = ("chutecli", sources_digest())
    except AttributeError:
        from numba.core.caching import NullCache

        dispatcher._cache = NullCache()


def jit(fn=None, **kw):
    """numba.njit with the package's settings: cached on disk (stamped, :func:`_stamp`),
    IEEE arithmetic (no fastmath, so results match numpy to round-off) and numpy's
    error model (x/0 gives inf or nan, as in the numpy path, instead of raising)."""
    import numba

    opts = {"cache": True, "error_model": "numpy", **kw}

    def make(f):
        dispatcher = numba.njit(**opts)(f)
        if opts["cache"]:
            _stamp(dispatcher)
        dispatchers.append(dispatcher)
        return dispatcher

    return make if fn is None else make(fn)
