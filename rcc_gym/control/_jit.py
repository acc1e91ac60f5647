r"""What every compiled piece of :mod:`rcc_gym.control` shares: numba's options and two small products.

Each equation of the law is one ``numba.njit`` function of one state, in the
module of the paper's section it belongs to; the public functions broadcast
it over leading batch dimensions (as a NumPy ufunc or generalised ufunc, or a
compiled loop), and :class:`~rcc_gym.control.RccFilter` calls it from one
compiled loop over the batch. ``cache=True`` keeps the machine code of the
``njit`` functions next to the sources (compiled once after an install; the
ufuncs are built per process, see :data:`UFUNC`); no ``fastmath``: the
exceedances use ``inf`` and exact comparisons.

numba keys a cached function on its own source file only, so a loop of
``filter.py`` that calls a function of ``bounds.py`` would keep the machine
code of an older ``bounds.py``; :func:`refresh_cache` drops the package's
cache whenever any of its sources changed.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np

JIT = {"cache": True, "nogil": True}
"""Options of every ``njit`` of the package."""

UFUNC = {"cache": False}
"""Options of every ``vectorize``/``guvectorize`` of the package (see :func:`vectorize`, :func:`guvectorize`).

Not cached on disk: numba's cache of a generalised ufunc is two files (the
kernel's and the ufunc's), and two processes compiling at once can write
them with different symbol names, after which every process that loads them
crashes (numba issue 10128, open in numba 0.68; the test suite's two workers
met it on a fresh clone). The ufuncs are built in each process on first use,
from the cached ``njit`` kernels they wrap.
"""


@nb.njit(**JIT)
def matvec(a: np.ndarray, x: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``a @ x`` for small matrices, without BLAS (numba's ``@`` needs SciPy's)."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        s = 0.0
        for j in range(a.shape[1]):
            s += a[i, j] * x[j]
        out[i] = s
    return out


@nb.njit(**JIT)
def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``a @ b`` for small matrices, without BLAS."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for p in range(a.shape[1]):
            aip = a[i, p]
            for j in range(b.shape[1]):
                out[i, j] += aip * b[p, j]
    return out


def vectorize(signatures: list[str]) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """``numba.vectorize(signatures)`` with :data:`UFUNC`, built on the first call rather than at import."""
    return _lazy(lambda func: nb.vectorize(signatures, **UFUNC)(func))


def guvectorize(signatures: list[str], layout: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """``numba.guvectorize(signatures, layout)`` with :data:`UFUNC`, built on the first call rather than at import."""
    return _lazy(lambda func: nb.guvectorize(signatures, layout, **UFUNC)(func))


def _lazy(
    build: Callable[[Callable[..., Any]], Callable[..., Any]],
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        built: list[Callable[..., Any]] = []

        @functools.wraps(func)
        def call(*args: Any) -> Any:
            if not built:
                built.append(build(func))
            return built[0](*args)

        return call

    return decorate


def refresh_cache(dispatcher: Any) -> None:
    """Delete the package's numba cache files if the sources of ``rcc_gym/control`` changed since they were written.

    ``dispatcher`` is any cached function of the package: its cache directory
    is the package's own (next to the sources, or under ``NUMBA_CACHE_DIR``). A
    digest of the sources is kept there; nothing happens while it matches,
    and any error (a read-only directory) leaves the cache as it is.
    """
    try:
        directory = Path(dispatcher._cache._cache_path)
        sources = sorted(Path(__file__).parent.glob("*.py"))
        digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()
        stamp = directory / "rcc_gym_control.sources"
        if stamp.is_file() and stamp.read_text() == digest:
            return
        for path in directory.glob("*.nb[ic]"):  # the directory holds this package's cache only
            path.unlink(missing_ok=True)
        directory.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except (AttributeError, OSError):
        return


refresh_cache(matvec)
