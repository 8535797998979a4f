"""One ``jax.random`` key per seed, derived from the user's integer seed alone.

A seed's key does not depend on which other seeds run beside it, so seed ``s`` gives the same run
alone or among 1000: the seed axis is an array axis, never a position in a shared random stream.
Inside a run the key is split into named streams (:func:`split_streams`), so that, say, a change in
how many noise draws a condition makes cannot shift the environment's draws.
"""

from __future__ import annotations

import numbers
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

SEED_LIMIT = 2**32
"""Seeds are integers in ``[0, 2**32)``: ``jax.random.key`` keeps 32 bits of a seed when 64-bit
integers are off (``2**32`` and ``0`` would give the same key), so larger seeds are refused."""

STREAMS = ("env", "agent", "noise")
"""The streams a run's key splits into, in the order of :class:`Streams`."""


class Streams(NamedTuple):
    """A run's independent random streams, each a key (or a key array of the seeds' shape)."""

    env: jax.Array
    """Environment resets and steps."""
    agent: jax.Array
    """Network initialisation, exploration, minibatch sampling."""
    noise: jax.Array
    """The scheme's reward noise (:func:`asrn.jax.scheme.apply`)."""


def seed_keys(seeds: Any) -> jax.Array:
    """Keys ``jax.random.key(s)`` for each integer seed ``s``, shape ``seeds.shape``.

    Concrete seeds are checked (integers in ``[0, 2**32)``, ``ValueError`` otherwise); traced ones
    (inside ``jit``) are taken as they are.
    """
    if isinstance(seeds, jax.core.Tracer):
        return jax.vmap(jax.random.key)(jnp.asarray(seeds).astype(jnp.uint32).reshape(-1)).reshape(jnp.shape(seeds))
    arr = np.asarray(seeds, dtype=object)
    flat = arr.reshape(-1)
    for s in flat:
        ok = isinstance(s, (numbers.Integral, np.integer)) and not isinstance(s, (bool, np.bool_))
        if not ok or not 0 <= int(s) < SEED_LIMIT:
            shown = repr(s) if len(repr(s)) <= 40 else repr(s)[:37] + "..."
            raise ValueError(f"seeds must be integers in [0, 2**32), got {shown}")
    values = np.array([int(s) for s in flat], dtype=np.uint32)
    if values.size == 0:
        raise ValueError("seeds must hold at least one seed")
    return jax.vmap(jax.random.key)(jnp.asarray(values)).reshape(arr.shape)


def split_streams(key: jax.Array) -> Streams:
    """The env, agent and noise streams of a run's key (works on a key array of any shape).

    ``fold_in`` with a fixed number per stream, rather than ``split``, so that a stream added later
    leaves the existing ones unchanged.
    """
    return Streams(*(_fold_in(key, i) for i in range(len(STREAMS))))


def _fold_in(key: jax.Array, i: int) -> jax.Array:
    if jnp.ndim(key) == 0:
        return jax.random.fold_in(key, i)
    flat = jax.vmap(lambda k: jax.random.fold_in(k, i))(key.reshape(-1))
    return flat.reshape(key.shape)


__all__ = ["SEED_LIMIT", "STREAMS", "Streams", "seed_keys", "split_streams"]
