"""Random numbers inside the compiled kernels: splitmix64 seeding, xoshiro256++, ziggurat normals.

Every agent owns a xoshiro256++ generator (Blackman and Vigna, 2018) whose four state words are
made with splitmix64 from a 128-bit root key and the agent's global index, so an agent's numbers
never depend on which thread runs it or on how many threads there are. Normal draws use a
256-layer ziggurat (Marsaglia and Tsang, 2000): one 64-bit draw in about 99% of cases.

The generator state travels as four ``uint64`` scalars returned by every function (never an
array), so that numba keeps it in registers across a whole agent's pulls.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from asrn._validate import check_int

_U64 = np.uint64
_GOLDEN = _U64(0x9E3779B97F4A7C15)
_MIX1 = _U64(0xBF58476D1CE4E5B9)
_MIX2 = _U64(0x94D049BB133111EB)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53
_TO_SIGNED = 2.0 * _TO_UNIT
"""2**-52: ``x * 2**-52 - 1`` is exactly ``2 * (x * 2**-53) - 1`` (scalings by powers of two are
exact), a uniform on [-1, 1) in one multiply."""


def ziggurat_tables(layers: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Layer widths ``x``, acceptance ratios ``x[i+1] / x[i]`` and ``f(x) = exp(-x^2/2)``.

    ``R`` and the common layer area ``V`` are Marsaglia and Tsang's values for 256 layers.
    """
    R = 3.6541528853610088
    V = 0.00492867323399
    x = np.empty(layers + 1)
    x[0] = V / math.exp(-0.5 * R * R)
    x[1] = R
    for i in range(2, layers):
        x[i] = math.sqrt(-2.0 * math.log(V / x[i - 1] + math.exp(-0.5 * x[i - 1] ** 2)))
    x[layers] = 0.0
    ratio = x[1:] / x[:-1]
    return x, ratio, np.exp(-0.5 * x * x), R


_ZX, _ZRATIO, _ZF, _ZR = ziggurat_tables()
# Global arrays are compiled into the kernels as constants: the tables need no argument.


def root_key(seed: int | np.random.SeedSequence) -> tuple[np.uint64, np.uint64]:
    """Two 64-bit words from ``SeedSequence(seed)``: the key from which every agent's stream is made."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(check_int("seed", seed))
    words = ss.generate_state(2, np.uint64)
    return np.uint64(words[0]), np.uint64(words[1])


@njit(inline="always")
def _rotl(x, k):
    return (x << _U64(k)) | (x >> _U64(64 - k))


@njit(inline="always")
def _splitmix(state):
    """One splitmix64 step: returns (output, new state)."""
    state = state + _GOLDEN
    z = state
    z = (z ^ (z >> _U64(30))) * _MIX1
    z = (z ^ (z >> _U64(27))) * _MIX2
    return z ^ (z >> _U64(31)), state


@njit(inline="always")
def seed_agent(root0, root1, agent):
    """xoshiro256++ state of one agent from the root key and the agent's global index."""
    h, _ = _splitmix(_U64(agent) ^ root1)
    state = h + root0
    s0, state = _splitmix(state)
    s1, state = _splitmix(state)
    s2, state = _splitmix(state)
    s3, state = _splitmix(state)
    return s0, s1, s2, s3


@njit(inline="always")
def next_bits(s0, s1, s2, s3):
    """xoshiro256++: returns (64 random bits, new state)."""
    out = _rotl(s0 + s3, 23) + s0
    t = s1 << _U64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    return out, s0, s1, s2, s3


@njit(inline="always")
def uniform(s0, s1, s2, s3):
    """A double in [0, 1) from the top 53 bits."""
    bits, s0, s1, s2, s3 = next_bits(s0, s1, s2, s3)
    return float(bits >> _U64(11)) * _TO_UNIT, s0, s1, s2, s3


@njit(inline="always")
def _uniform_open(s0, s1, s2, s3):
    """A double in (0, 1), safe for ``log``."""
    bits, s0, s1, s2, s3 = next_bits(s0, s1, s2, s3)
    return (float(bits >> _U64(11)) + 0.5) * _TO_UNIT, s0, s1, s2, s3


@njit(inline="always")
def normal(s0, s1, s2, s3):
    """A standard normal draw by the ziggurat method.

    The common case is inlined into the caller; the rare rest is :func:`_normal_slow`.
    """
    bits, s0, s1, s2, s3 = next_bits(s0, s1, s2, s3)
    i = np.intp(bits & _U64(0xFF))
    u = float(bits >> _U64(11)) * _TO_SIGNED - 1.0
    if abs(u) < _ZRATIO[i]:
        return u * _ZX[i], s0, s1, s2, s3
    return _normal_slow(i, u, s0, s1, s2, s3)


@njit
def _normal_slow(i, u, s0, s1, s2, s3):
    """The ziggurat outside a layer's inner rectangle: the tail, or a wedge test, else retry."""
    zx, zratio, zf, zr = _ZX, _ZRATIO, _ZF, _ZR
    while True:
        if i == 0:
            # Base layer outside [-R, R]: Marsaglia's exact sampler of the normal tail.
            while True:
                a, s0, s1, s2, s3 = _uniform_open(s0, s1, s2, s3)
                b, s0, s1, s2, s3 = _uniform_open(s0, s1, s2, s3)
                xt = -math.log(a) / zr
                yt = -math.log(b)
                if yt + yt >= xt * xt:
                    break
            return (zr + xt) if u > 0.0 else -(zr + xt), s0, s1, s2, s3
        x = u * zx[i]
        y, s0, s1, s2, s3 = uniform(s0, s1, s2, s3)
        if zf[i] + y * (zf[i + 1] - zf[i]) < math.exp(-0.5 * x * x):
            return x, s0, s1, s2, s3
        bits, s0, s1, s2, s3 = next_bits(s0, s1, s2, s3)
        i = np.intp(bits & _U64(0xFF))
        u = float(bits >> _U64(11)) * _TO_SIGNED - 1.0
        if abs(u) < zratio[i]:
            return u * zx[i], s0, s1, s2, s3


@njit(cache=True)
def _normals_kernel(root0, root1, n_streams, n_draws):
    out = np.empty((n_streams, n_draws))
    for a in range(n_streams):
        s0, s1, s2, s3 = seed_agent(root0, root1, a)
        for j in range(n_draws):
            z, s0, s1, s2, s3 = normal(s0, s1, s2, s3)
            out[a, j] = z
    return out


def fast_normals(seed: int, n_streams: int, n_draws: int) -> np.ndarray:
    """Standard normal draws of the kernels' generator, ``(n_streams, n_draws)`` (for tests)."""
    root0, root1 = root_key(seed)
    return _normals_kernel(root0, root1, n_streams, n_draws)
