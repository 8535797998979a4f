"""Seeds times conditions in resumable chunks with the JAX engine's runner (asrn.jax.runner).

Each chunk is computed once and written atomically; a second pass of the same study reads every
chunk from disk, and a pass with other settings is refused before anything runs.
"""

import numpy as np

from asrn.jax.runner import ChunkStore, UsageError, code_digest, layout, run

SETTINGS = {"task": "toy", "steps": 1000}  # every setting that makes the numbers
CODE = code_digest(["asrn.jax.scheme", "asrn.jax.seeding"])  # the code that makes them
chunks = layout(seeds=10, seed_start=0, width=4, conditions=["none", "asrn"], prefix="p0-")  # 4 + 4 + 2 seeds
calls = []


def compute(chunk):  # in a real study: one compiled call for the chunk's seeds x conditions
    calls.append(chunk.name)
    rng = np.random.default_rng(list(chunk.seeds))
    rows = [{"seed": s, "condition": c, "score": float(rng.random())} for c in chunk.conditions for s in chunk.seeds]
    return rows, {"curves": rng.random((chunk.runs, 5))}, {}


for _pass in range(2):
    store = ChunkStore("study", "chunks", SETTINGS, CODE)
    print(store.prepare(force=False))  # "new", then "resume"
    store.check_free([c.name for c in chunks])  # a file of yours at a chunk's path is refused, by name
    done = run(store, chunks, compute, progress=False)
print("computed:", calls, "rows:", sum(len(d.rows) for d in done))  # each chunk once: 20 rows

try:
    ChunkStore("study", "chunks", {**SETTINGS, "steps": 2000}, CODE).prepare(force=False)
except UsageError as err:
    print("refused:", err)  # ... holds a study with other settings (it differs in steps) ...
