r"""What every compiled piece of :mod:`rcc_gym.control` shares: numba's options and two small products.

Each equation of the law is one ``numba.njit`` function of one state, in the
module of the paper's section it belongs to; the public functions broadcast
it over leading batch dimensions (as a NumPy ufunc or generalised ufunc, or a
compiled loop), and :class:`~rcc_gym.control.RccFilter` calls it from one
compiled loop over the batch. ``cache=True`` keeps the machine code next to
the sources (compiled once after an install); no ``fastmath``: the
exceedances use ``inf`` and exact comparisons.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numba as nb
import numpy as np

JIT = {"cache": True, "nogil": True}
"""Options of every ``njit`` of the package."""

UFUNC = {"cache": True}
"""Options of every ``vectorize``/``guvectorize`` of the package (see :func:`vectorize`, :func:`guvectorize`)."""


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
    """``numba.vectorize(signatures, cache=True)``, built on the first call rather than at import."""
    return _lazy(lambda func: nb.vectorize(signatures, **UFUNC)(func))


def guvectorize(signatures: list[str], layout: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """``numba.guvectorize(signatures, layout, cache=True)``, built on the first call rather than at import."""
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
