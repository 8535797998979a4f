"""One key per seed: jax.random.key(seed) whatever the other seeds, named streams, refusals."""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402

from asrn.jax.seeding import STREAMS, Streams, seed_keys, split_streams  # noqa: E402


def _data(keys) -> np.ndarray:
    return np.asarray(jax.random.key_data(keys))


def test_a_seeds_key_is_jax_random_key_of_it_alone_or_among_others():
    many = seed_keys(np.arange(1000))
    assert many.shape == (1000,)
    for s in (0, 1, 999):
        np.testing.assert_array_equal(_data(many[s]), _data(jax.random.key(s)))
        np.testing.assert_array_equal(_data(seed_keys(s)), _data(jax.random.key(s)))
    np.testing.assert_array_equal(_data(seed_keys([7, 3])[1]), _data(seed_keys(np.arange(10))[3]))
    assert len({tuple(row) for row in _data(many)}) == 1000
    np.testing.assert_array_equal(_data(seed_keys(2**32 - 1)), _data(jax.random.key(np.uint32(2**32 - 1))))
    assert seed_keys(np.arange(6).reshape(2, 3)).shape == (2, 3)


def test_traced_seeds_give_the_same_keys():
    traced = jax.jit(seed_keys)(jnp.arange(4))
    np.testing.assert_array_equal(_data(traced), _data(seed_keys(range(4))))


def test_streams_are_distinct_and_the_same_per_seed_in_a_batch():
    streams = split_streams(seed_keys([0, 1, 2]))
    assert isinstance(streams, Streams) and streams._fields == STREAMS
    assert all(k.shape == (3,) for k in streams)
    rows = {tuple(_data(k)[i]) for k in streams for i in range(3)}
    assert len(rows) == 9  # three streams of three seeds, all different
    alone = split_streams(seed_keys(1))
    for batch_key, key in zip(streams, alone, strict=True):
        np.testing.assert_array_equal(_data(batch_key)[1], _data(key))
    np.testing.assert_array_equal(_data(alone.noise), _data(jax.random.fold_in(jax.random.key(1), 2)))


@pytest.mark.parametrize("bad", [-1, 2**32, 1.0, True, "3", [0, -5], [], np.float32(2.0)])
def test_bad_seeds_are_refused(bad):
    with pytest.raises(ValueError, match="seeds must"):
        seed_keys(bad)
