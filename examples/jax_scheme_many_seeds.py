"""The JAX scheme for 1000 seeds in one compiled program, beside asrn.scheme on the same stream.

Run: python examples/jax_scheme_many_seeds.py (needs asrn[jax]; some seconds, most of them compiling)."""

import jax
import numpy as np

from asrn import ASRN, ASRNConfig
from asrn.jax import scheme as js

rng = np.random.default_rng(0)
arm = rng.integers(0, 2, 400)                                         # a stream of boring (0) and interesting (1) pulls
r = np.where(arm == 1, rng.normal(1.0, 10.0, 400), 0.0).astype(np.float32)
v = np.where(arm == 1, np.abs(0.1 * r) + 0.05, 0.0).astype(np.float32)  # the learner's |alpha * delta|

params = js.SchemeParams(calibration=200, n_bins=4)
one_seed = jax.jit(lambda key: js.apply(params, js.init(params), v, r, key, js.noise_params("asrn")))
states, r_used = jax.vmap(one_seed)(jax.random.split(jax.random.key(0), 1000))   # 1000 seeds, one program
print("noise per bin (JAX):  ", np.asarray(states.noise[0]).round(3), r_used.shape)

reference = ASRN(ASRNConfig(calibration=200, n_bins=4), rng=0)
reference(v.astype(np.float64), r.astype(np.float64))
print("noise per bin (numpy):", reference.N.round(3))
