"""Tolerances for comparing two float32 computations of the same potential (batched vs single-env paths).

Why relative, and why 1e-4: a potential is the output of a float32 network, the encoder (matmuls reducing over
384-1536 terms) and the head (reductions over up to 4096 terms). The batched path and the single-env path evaluate
the same sums, but a GEMM kernel chooses its blocking, and so the order in which it adds a dot product's terms, by
the batch size, the CPU's vector width (AVX2 vs AVX512) and the thread count. Reordering a float32 sum of K terms
changes it by at most about K * eps * sum|terms| (eps = 2**-24 for round-to-nearest; Higham, "Accuracy and
Stability of Numerical Algorithms", 4.2), and by about sqrt(K) * eps * sum|terms| in practice, since the rounding
errors have random signs. With K <= 4096 and ~10 such reductions chained from pixels to the score, each
normalised (LayerNorm) so that sum|terms| stays of the order of the value itself: 10 * sqrt(4096) * 2**-24 ~ 4e-5
of the value's scale. 1e-4 leaves a factor ~2.5 over that estimate; measured differences are ~1.7e-5 (AVX2-only
EPYC, one thread: 1.04e-5 on potentials of 0.3-0.6). The scale is max(1, |value|): potentials are ~[0, 1] and a
value near zero carries the rounding of the O(1) activations that produced it.

A real bug (a wrong frame, a wrong sub-env order, a stale potential) moves a potential by >= 1e-3, ten times more;
``tests/test_tolerances.py`` shows that these comparisons catch each of them.
"""

from __future__ import annotations

import numpy as np

FLOAT32_REL = 1e-4


def float32_tol(*values: float, terms: float = 1.0) -> float:
    """The absolute tolerance for comparing float32 results of magnitude ``values``.

    ``terms``: how many such results were added with O(1) weights (a PBRS reward ``r + gamma*phi' - phi`` carries
    the rounding of two potentials: ``1 + gamma``).
    """
    scale = max([1.0, *(abs(float(v)) for v in values)])
    return FLOAT32_REL * terms * scale


def assert_float32_close(actual, expected, terms: float = 1.0, msg: object = "") -> None:
    """``actual`` equals ``expected`` elementwise up to :func:`float32_tol` (arrays or scalars)."""
    a = np.asarray(actual, np.float64)
    e = np.asarray(expected, np.float64)
    if a.shape != e.shape:
        raise AssertionError(f"shapes differ: {a.shape} vs {e.shape} {msg}")
    tol = FLOAT32_REL * terms * np.maximum(1.0, np.maximum(np.abs(a), np.abs(e)))
    bad = np.abs(a - e) > tol
    if bad.any():
        i = tuple(int(k) for k in np.argwhere(bad)[0]) if a.ndim else ()
        raise AssertionError(f"float32 results differ beyond {FLOAT32_REL:g} x {terms:g} (relative, scale >= 1) at "
                             f"{i}: {float(a[i])!r} vs {float(e[i])!r} (|diff| {abs(a[i] - e[i]):.3g}) {msg}")
