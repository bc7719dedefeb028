"""The measurement-noise generator: xoshiro256** 1.0 seeded by splitmix64, Box–Muller normals.

One generator for the library, the pythonfmu FMUs and the native FMUs, so that a noisy run gives
the same numbers in all three.  The algorithm (``noise.c``, docs/numerics.md):

* seed: the state s[0..3] is four successive splitmix64 outputs from the 64-bit seed;
* next: one xoshiro256** 1.0 step (Blackman & Vigna), a 64-bit word;
* uniform: u = ((next >> 11) + 1) · 2⁻⁵³ ∈ (0, 1];
* normal: z = sqrt(−2 ln u1) · cos(6.283185307179586 · u2) from two uniforms u1 then u2; no
  spare value is kept, so the four state words are the whole state.

:class:`NormalGenerator` calls the C library (:func:`softfmu.runtime.driver.shared`) when it
loads and otherwise runs the pure-Python mirror below, which evaluates the same expression with
``math.log``/``math.sqrt``/``math.cos`` — the same libm as the C code in this process — and is
bit-identical to it (tests/test_noise.py).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence

import numpy as np

from ..errors import BuildError, ParameterError
from . import driver

MASK = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15
TWO_PI = 6.283185307179586
_ULP = 2.0**-53
_BLOCK = 512  # normals the C generator draws at a time


def splitmix64(x: int) -> tuple[int, int]:
    """One splitmix64 step: (new counter, output)."""
    x = (x + GOLDEN) & MASK
    z = x
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return x, z ^ (z >> 31)


def seed_state(seed: int) -> list[int]:
    """The four state words for ``seed`` (the first four splitmix64 outputs)."""
    x, s = int(seed), []
    for _ in range(4):
        x, z = splitmix64(x)
        s.append(z)
    return s


def xoshiro_next(s: list[int]) -> int:
    """One xoshiro256** 1.0 output; advances ``s`` (4 words) in place."""
    s1 = s[1]
    r = (s1 * 5) & MASK
    result = ((((r << 7) | (r >> 57)) & MASK) * 9) & MASK
    t = (s1 << 17) & MASK
    s[2] ^= s[0]
    s[3] ^= s1
    s[1] = s1 ^ s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = ((s[3] << 45) | (s[3] >> 19)) & MASK
    return result


def normal(s: list[int]) -> float:
    """One standard normal from the state ``s`` (the Python mirror of sf_rng_normal)."""
    u1 = ((xoshiro_next(s) >> 11) + 1) * _ULP
    u2 = ((xoshiro_next(s) >> 11) + 1) * _ULP
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


class _Rng(ctypes.Structure):
    _fields_ = [("s", ctypes.c_uint64 * 4)]


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or int(seed) != seed or not 0 <= seed <= MASK:
        raise ParameterError(f"Noise: seed must be an integer in [0, 2^64), got {seed!r}.")
    return int(seed)


class NormalGenerator:
    """Standard normals from the seeded generator; C when the runtime library loads.

    native : None (default) uses C when it loads, False forces the Python mirror, True requires
        C (RuntimeError when the library is not there).
    """

    def __init__(self, seed: int = 0, native: bool | None = None) -> None:
        lib = driver.shared() if native is not False else None
        if lib is not None and not hasattr(lib, "sf_rng_normals"):
            lib = None
        if native and lib is None:
            raise BuildError("The runtime C library (noise.c) is not available.")
        self._lib = lib
        self._c = _Rng()
        self._s: list[int] = []
        # the C generator draws _BLOCK normals at a time into _buf (one call instead of one
        # per sample); _buf[_pos:_fill] are drawn but not yet handed out, _start is the
        # generator's state before _buf was drawn (the logical state is _start advanced by _pos)
        self._buf = np.empty(_BLOCK)
        self._pos = self._fill = 0
        self._start = _Rng()
        self._ptr = (ctypes.addressof(self._c), self._buf.ctypes.data)
        self.state = seed_state(_check_seed(seed))

    @property
    def native(self) -> bool:
        """True when the C generator draws the numbers."""
        return self._lib is not None

    @property
    def state(self) -> list[int]:
        """The four state words (Python ints, JSON-serialisable): the state after the normals
        handed out so far (the block drawn ahead does not show)."""
        if self._lib is None:
            return list(self._s)
        if self._pos == self._fill:
            return list(self._c.s)
        r = _Rng()
        r.s[:] = list(self._start.s)
        if self._pos:
            scratch = np.empty(self._pos)  # held: the call writes into it
            self._lib.sf_rng_normals(ctypes.byref(r), scratch.ctypes.data, self._pos)
        return list(r.s)

    @state.setter
    def state(self, words: Sequence[int]) -> None:
        w = [int(v) for v in words]
        if len(w) != 4 or any(not 0 <= v <= MASK for v in w) or not any(w):
            raise ParameterError(
                f"Noise generator state must be 4 words in [0, 2^64), not all 0, got {words!r}."
            )
        if self._lib is not None:
            self._c.s[:] = w
            self._pos = self._fill = 0
        else:
            self._s = w

    def normals(self, n: int) -> np.ndarray:
        """The next ``n`` standard normals, (n,): the same numbers however the draws are
        split into calls (the C generator serves them from a block drawn ahead)."""
        if self._lib is None:
            out = np.empty(n)
            s = self._s
            for i in range(n):
                out[i] = normal(s)
            return out
        pos = self._pos
        if pos + n <= self._fill:
            self._pos = pos + n
            return self._buf[pos : pos + n].copy()
        out = np.empty(n)
        have = self._fill - pos
        out[:have] = self._buf[pos : self._fill]
        rest = n - have
        if rest >= _BLOCK:  # more than a block: straight into the result
            self._lib.sf_rng_normals(self._ptr[0], out[have:].ctypes.data, rest)
            self._pos = self._fill = 0
            return out
        ctypes.memmove(ctypes.addressof(self._start), self._ptr[0], ctypes.sizeof(_Rng))
        self._lib.sf_rng_normals(*self._ptr, _BLOCK)
        self._fill, self._pos = _BLOCK, rest
        out[have:] = self._buf[:rest]
        return out
