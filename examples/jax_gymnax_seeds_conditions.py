"""Eight seeds times three conditions of DQN on gymnax's Catch, in one compiled program, evaluated.

The condition is data (asrn.jax.scheme.NoiseParams: one value per run), so none, asrn and a
uniform sigma share one compile; every seed gets its own key, so a seed's run is the same alone
or among the 24. About a minute on a laptop's CPU, most of it the compile.
"""

import gymnax
import jax
import numpy as np

from asrn.jax import dqn, evaluate, scheme, seeding

env, params = gymnax.make("Catch-bsuite")
cfg = dqn.DQNConfig(  # a short run; asrn suite uses the published settings of each task
    steps=20_000,
    learning_rate=2.5e-4,
    batch_size=64,
    buffer_size=10_000,
    learning_starts=1_000,
    gamma=0.99,
    target_update_interval=500,
    train_freq=4,
    exploration_fraction=0.5,
    exploration_final_eps=0.05,
)
asrn = scheme.SchemeParams(n_bins=10, calibration=cfg.learned_transitions() // 10)
train = dqn.make_train(cfg, env, params, asrn)

seeds = np.arange(8)
conditions = {"none": (0.0, 0.0, 0.0), "asrn": (1.0, 0.0, 0.0), "uniform 0.1": (0.0, 0.1, 0.0)}
keys = seeding.seed_keys(np.tile(seeds, len(conditions)))  # the same seeds under every condition
noise = scheme.NoiseParams(
    *(np.repeat(np.array(list(conditions.values()), np.float32)[:, i], len(seeds)) for i in range(3))
)
out = train(keys, noise)  # every run at once: leaves have a leading axis of 24
eval_keys = jax.vmap(lambda k: jax.random.fold_in(k, 1))(keys)  # evaluation episodes of their own
returns = np.asarray(evaluate.evaluate(cfg, env, params, out, eval_keys, episodes=20)).reshape(len(conditions), -1)
for (name, _), r in zip(conditions.items(), returns, strict=True):
    print(f"{name:12} mean greedy return {r.mean():+.2f}  per seed {np.round(r, 2)}")
