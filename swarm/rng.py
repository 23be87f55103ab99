"""Seeded randomness keyed by purpose (docs/spec.md §5).

Every random draw comes from a key ``(seed, purpose, id1, id2, ...)``, never from
a shared stream, so the result of a draw does not depend on which process makes
it or in which order draws happen. Two forms:

* :func:`uniform` / :func:`uniform_array`: one float in [0, 1) per key, from a
  splitmix64-style counter hash. Cheap (no generator object), identical in the
  scalar and the vectorized form, and identical across processes and runs.
* :func:`generator`: a numpy ``Generator`` for bulk draws (scenario generation).
"""

from __future__ import annotations

import zlib

import numpy as np
from numpy.typing import NDArray

_MASK = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15
_M1 = 0xBF58476D1CE4E5B9
_M2 = 0x94D049BB133111EB


def purpose_code(purpose: str) -> int:
    """A stable 32-bit code for a purpose name (Python's ``hash`` is salted per process)."""
    return zlib.crc32(purpose.encode("utf-8"))


def _mix(z: int) -> int:
    z = (z ^ (z >> 30)) * _M1 & _MASK
    z = (z ^ (z >> 27)) * _M2 & _MASK
    return z ^ (z >> 31)


def _key_hash(parts: tuple[int, ...]) -> int:
    h = 0
    for p in parts:
        h = _mix((h + _GOLDEN + (p & _MASK)) & _MASK)
    return h


def uniform(seed: int, purpose: str, *ids: int) -> float:
    """A float in [0, 1) determined by ``(seed, purpose, *ids)`` alone."""
    h = _key_hash((seed, purpose_code(purpose), *ids))
    return (h >> 11) * (1.0 / (1 << 53))


def _mix_np(z: NDArray[np.uint64]) -> NDArray[np.uint64]:
    z = (z ^ (z >> np.uint64(30))) * np.uint64(_M1)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(_M2)
    return z ^ (z >> np.uint64(31))


def uniform_array(seed: int, purpose: str, *ids: int | NDArray[np.integer]) -> NDArray[np.float64]:
    """Vectorized :func:`uniform`: ids may be arrays (broadcast together). The leading
    scalar parts are hashed in Python and a scalar part after an array is one constant
    added (the same sums modulo 2**64, so the same draws, with fewer array passes)."""
    parts = (seed, purpose_code(purpose), *ids)
    k = 0
    while k < len(parts) and isinstance(parts[k], int | np.integer):
        k += 1
    h0 = _key_hash(tuple(int(p) for p in parts[:k]))
    rest = [np.asarray(p) for p in parts[k:]]
    shape = np.broadcast_shapes(*(p.shape for p in rest)) if rest else ()
    h = np.full(shape, h0, dtype=np.uint64)
    with np.errstate(over="ignore"):
        for p in rest:
            if p.ndim == 0:
                h = _mix_np(h + np.uint64((_GOLDEN + (int(p) & _MASK)) & _MASK))
                continue
            # two's-complement view of negative ids, exactly as `p & _MASK` in the scalar form
            pu = np.broadcast_to(p.astype(np.int64).view(np.uint64), shape)
            h = _mix_np(h + np.uint64(_GOLDEN) + pu)
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


def generator(seed: int, purpose: str, *ids: int) -> np.random.Generator:
    """A numpy generator for bulk draws, seeded by ``(seed, purpose, *ids)``."""
    if seed < 0 or any(i < 0 for i in ids):
        raise ValueError(f"seed and ids must be non-negative, got seed={seed}, ids={ids}")
    return np.random.default_rng(np.random.SeedSequence([seed, purpose_code(purpose), *ids]))


def key_state(seed: int, purpose: str, *prefix: int) -> int:
    """The hash state after ``(seed, purpose, *prefix)``: a draw keyed by further ids
    continues from it (compiled code that draws keyed uniforms starts here)."""
    return _key_hash((seed, purpose_code(purpose), *prefix))


def uniform_prefixed(seed: int, purpose: str, prefix: tuple[int, ...],
                     *ids: int | NDArray[np.integer]) -> NDArray[np.float64]:
    """``uniform_array(seed, purpose, *prefix, *ids)``: the scalar ``prefix`` named apart
    (where a caller keeps it as a key; :func:`uniform_array` hashes leading scalars once in
    Python, so the two cost the same)."""
    return uniform_array(seed, purpose, *prefix, *ids)
