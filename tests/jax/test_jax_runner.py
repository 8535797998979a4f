"""The resumable runner of batches of runs (asrn.jax.runner): its folder's rules, each checked
before anything is computed, its chunks, and a store rebuilt in another process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jax")

from asrn._io import OutputDir, UsageError  # noqa: E402
from asrn.jax import runner  # noqa: E402
from asrn.jax.runner import Chunk, ChunkStore, layout  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SPEC = {"config": {"steps": 100, "lr": 0.001}, "seeds": {"start": 0, "count": 5}}
CODE = {"asrn.jax.fake_agent": "a" * 64, "asrn.jax.fake_env": "b" * 64}


def _store(out, spec=SPEC, code=CODE, folder="jax"):
    return ChunkStore(out, folder, spec, code)


def _rows(chunk: Chunk) -> list[dict]:
    return [{"seed": s, "condition": c, "score": s / 10 + len(str(c))} for c in chunk.conditions for s in chunk.seeds]


def _compute(chunk: Chunk):
    return _rows(chunk), {"curves": np.arange(chunk.runs * 3, dtype=np.float64).reshape(chunk.runs, 3)}, {"k": 1}


def _snapshot(path: Path) -> dict[str, bytes]:
    return {p.relative_to(path).as_posix(): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def test_a_new_study_resumes_and_a_changed_one_is_refused_naming_what_changed(tmp_path):
    out = tmp_path / "out"
    store = _store(out)
    assert store.check() == "new" and not out.exists()  # deciding creates nothing
    assert store.prepare() == "new"
    manifest = json.loads((out / "jax" / "manifest.json").read_text())
    assert manifest["spec"] == SPEC and manifest["code_files"] == CODE and manifest["code_sha256"] == store.code_sha256
    chunks = layout(5, 0, 2, ["none", "asrn"], prefix="p0-")
    runner.run(store, chunks, _compute, progress=False)
    assert _store(out).prepare() == "resume"
    before = _snapshot(out)
    other = {**SPEC, "config": {"steps": 200, "lr": 0.001}}
    with pytest.raises(UsageError, match=r"other settings \(it differs in config\.steps\).*--force"):
        _store(out, spec=other).prepare()
    with pytest.raises(UsageError, match=r"other code \(asrn\.jax\.fake_env changed since\).*--force"):
        _store(out, code={**CODE, "asrn.jax.fake_env": "c" * 64}).prepare()
    with pytest.raises(UsageError, match="other code .digest"):
        _store(out, code="d" * 64).prepare()  # a bare digest: the digests are named instead
    assert _snapshot(out) == before  # refused: nothing written
    # --force: every chunk of the old code goes; none is reused, none mixed with the new ones
    new = _store(out, code={**CODE, "asrn.jax.fake_env": "c" * 64})
    assert new.prepare(force=True) == "restart"
    assert sorted(p.name for p in (out / "jax").rglob("*") if p.is_file()) == ["manifest.json"]
    calls = []
    runner.run(new, chunks, lambda c: calls.append(c.name) or _compute(c), progress=False)
    assert calls == ["p0-0000", "p0-0001", "p0-0002"]
    assert {json.loads(p.read_text())["code_sha256"] for p in (out / "jax" / "chunks").glob("*.json")} == {
        new.code_sha256
    }


def test_chunks_are_written_arrays_first_read_back_and_never_padded(tmp_path):
    chunks = layout(5, 10, 2, ["none", "asrn"], prefix="p0-")
    assert [c.seeds for c in chunks] == [(10, 11), (12, 13), (14,)]  # the last one short, not padded
    assert [c.runs for c in chunks] == [4, 4, 2]
    assert layout(1, 0, 100000, ["a"])[0].runs == 1
    store = _store(tmp_path)
    store.prepare()
    done = runner.run(store, chunks, _compute, progress=False)
    assert all(d.computed for d in done)
    got = store.read("p0-0002", chunks[2].expect())
    assert got["rows"] == _rows(chunks[2]) and got["arrays"]["curves"].shape == (2, 3)
    assert got["meta"]["k"] == 1 and got["meta"]["seeds"] == [14] and got["meta"]["seconds"] >= 0
    assert store.read("p0-0002", {"seeds": [14, 15]}) is None  # not the chunk the caller expects
    assert store.read("p0-0009") is None
    record = json.loads((tmp_path / "jax" / "chunks" / "p0-0000.json").read_text())
    assert record["spec_sha256"] == store.spec_sha256 and record["arrays"] == ["curves"]
    # A chunk killed between its two files (arrays written, record not) is not done, and is redone.
    (tmp_path / "jax" / "chunks" / "p0-0001.json").unlink()
    again = _store(tmp_path)
    assert again.prepare() == "resume"
    redo = runner.run(again, chunks, _compute, progress=False)
    assert [d.computed for d in redo] == [False, True, False]
    assert [d.rows for d in redo] == [d.rows for d in done]
    with pytest.raises(UsageError, match="seeds must be in \\[0, 2\\*\\*32\\)"):
        layout(2, 2**32 - 1, 2, ["a"], limit=2**32)


def test_foreign_edited_and_linked_chunk_files_are_refused_before_anything_runs(tmp_path):
    chunks = layout(4, 0, 2, ["x"], prefix="p0-")
    store = _store(tmp_path)
    store.prepare()
    runner.run(store, chunks[:1], _compute, progress=False)
    names = [c.name for c in chunks]
    store.check_free(names)  # its own chunk and absent ones are free
    user = tmp_path / "jax" / "chunks" / "p0-0001.npz"
    user.write_bytes(b"mine")
    with pytest.raises(UsageError, match="p0-0001.npz' was not written by asrn.*even with --force"):
        _store(tmp_path).check_free(names)
    with pytest.raises(UsageError, match="p0-0001.npz' was not written by asrn"):
        _store(tmp_path).check(force=True)  # a restart would delete it: refused too
    user.unlink()
    edited = tmp_path / "jax" / "chunks" / "p0-0000.json"
    edited.write_text(edited.read_text().replace('"k": 1', '"k": 2'))
    with pytest.raises(UsageError, match="p0-0000.json' was not written by asrn, or was changed since"):
        _store(tmp_path).check_free(names)
    with pytest.raises(UsageError, match="changed since"):
        store.read("p0-0000")
    # a link where the chunks folder is due
    linked = tmp_path / "linked"
    target = tmp_path / "elsewhere"
    target.mkdir()
    (linked / "jax").mkdir(parents=True)
    (linked / "jax" / "chunks").symlink_to(target)
    with pytest.raises(UsageError, match="chunks' is a symbolic link"):
        _store(linked).check()
    with pytest.raises(UsageError, match="symbolic link"):
        _store(linked).check_free(names)
    assert list(target.iterdir()) == []


def test_a_chunk_of_other_code_copied_in_is_not_reused(tmp_path):
    chunks = layout(2, 0, 2, ["x"], prefix="p0-")
    a, b = tmp_path / "a", tmp_path / "b"
    sa = _store(a)
    sa.prepare()
    runner.run(sa, chunks, _compute, progress=False)
    sb = _store(b, code={**CODE, "asrn.jax.fake_agent": "e" * 64})
    sb.prepare()
    # the other study's chunk, written into b by asrn (so owned), is not taken for b's
    owner = OutputDir(b, force=True)
    for ext in (".npz", ".json"):
        owner.write_bytes(f"jax/chunks/p0-0000{ext}", (a / "jax" / "chunks" / f"p0-0000{ext}").read_bytes())
    assert sb.read("p0-0000", chunks[0].expect()) is None
    done = runner.run(sb, chunks, _compute, progress=False)
    assert done[0].computed
    assert json.loads((b / "jax" / "chunks" / "p0-0000.json").read_text())["code_sha256"] == sb.code_sha256


def test_a_folder_of_chunks_without_a_manifest_is_not_taken_over_without_force(tmp_path):
    store = _store(tmp_path)
    store.prepare()
    runner.run(store, layout(2, 0, 1, ["x"]), _compute, progress=False)
    OutputDir(tmp_path, force=True).remove("jax/manifest.json")
    with pytest.raises(UsageError, match="holds chunks but no manifest.*--force"):
        _store(tmp_path).check()
    assert _store(tmp_path).prepare(force=True) == "restart"
    assert not list((tmp_path / "jax" / "chunks").glob("*"))


def test_a_killed_writers_temporaries_are_cleared_and_nothing_else(tmp_path):
    store = _store(tmp_path)
    store.prepare()
    chunks_dir = tmp_path / "jax" / "chunks"
    chunks_dir.mkdir()
    (chunks_dir / ".p0-0000.tmp4242.npz").write_bytes(b"half")
    (chunks_dir / ".notes.txt").write_text("a user's hidden file")
    assert _store(tmp_path).prepare() == "resume"
    assert sorted(p.name for p in chunks_dir.iterdir()) == [".notes.txt"]


def test_a_worker_process_rebuilds_the_store_and_writes_its_own_chunk(tmp_path):
    store = _store(tmp_path)
    store.prepare()
    chunk = layout(3, 0, 3, ["asrn"], prefix="w-")[0]
    code = (
        "import sys, numpy as np\n"
        "from asrn.jax.runner import ChunkStore\n"
        "s = ChunkStore.attach(sys.argv[1], 'jax', sys.argv[2])\n"
        "meta = {'seeds': [0, 1, 2], 'conditions': ['asrn']}\n"
        "s.write('w-0000', [{'seed': 0, 'score': 0.5}], {'x': np.ones(3)}, meta)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.fspath(REPO / "src")}
    res = subprocess.run([sys.executable, "-c", code, os.fspath(tmp_path), store.digest], capture_output=True, env=env)
    assert res.returncode == 0, res.stderr.decode()
    got = store.read("w-0000", chunk.expect())
    assert got["rows"] == [{"seed": 0, "score": 0.5}] and list(got["arrays"]["x"]) == [1.0, 1.0, 1.0]
    assert OutputDir(tmp_path).owned("jax/chunks/w-0000.json")
    with pytest.raises(UsageError, match="no longer holds the study"):
        ChunkStore.attach(tmp_path, "jax", "0" * 64)
    with pytest.raises(UsageError, match="runs other code"):
        ChunkStore.attach(tmp_path, "jax", store.digest, code="f" * 64)
    assert ChunkStore.attach(tmp_path, "jax", store.digest, code=CODE).digest == store.digest


def test_size_and_memory_are_refused_with_the_estimate_and_the_largest_that_fits():
    assert runner.check_runs(10, 3) == 30
    with pytest.raises(UsageError, match=r"--seeds 1000000000 x 3 condition\(s\).*at most --seeds 33333"):
        runner.check_runs(10**9, 3)

    def estimate(n):  # 1 GiB fixed, 1 MiB a run
        return 2**30 + n * 2**20

    assert runner.check_batch(estimate, 100, "dqn", available=8 * 2**30) == estimate(100)
    with pytest.raises(UsageError, match=r"dqn: a batch of 30000 runs needs about 30\.3 GiB.*8\.0 GiB is "
                       r"available; the largest that fits is --chunk 2116") as err:  # fmt: skip
        runner.check_batch(estimate, 30000, "dqn", per=3, available=8 * 2**30)
    fits = 3 * 2116  # (0.9 * 8 GiB - 1 GiB) / 1 MiB = 6348 runs, 3 a seed
    assert estimate(fits) <= 0.9 * 8 * 2**30 < estimate(3 * 2117)
    assert "--chunk" in str(err.value)
    with pytest.raises(UsageError, match="not even --chunk 1 fits"):
        runner.check_batch(estimate, 10, "dqn", available=2**30)
    assert runner.largest_batch(lambda n: n, 10.5, 100) == 10 and runner.largest_batch(lambda n: n, 0.5, 9) == 0


def test_the_code_digest_follows_the_source_and_names_missing_modules(tmp_path, monkeypatch):
    pkg = tmp_path / "probe_pkg_runner"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "agent.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(os.fspath(tmp_path))
    first = runner.code_files(["probe_pkg_runner.agent"])
    digest = runner.code_digest(["probe_pkg_runner.agent"])
    assert digest == runner.files_digest(first) and len(digest) == 64
    (pkg / "agent.py").write_text("X = 2\n")
    assert runner.code_digest(["probe_pkg_runner.agent"]) != digest
    assert "probe_pkg_runner.agent" not in sys.modules  # found, not imported
    with pytest.raises(ValueError, match="'probe_pkg_runner.nothing' has no source file"):
        runner.code_files(["probe_pkg_runner.nothing"])


def test_output_files_are_checked_reading_only(tmp_path):
    out = tmp_path / "new"
    runner.check_outputs(out, ["seeds.csv"], replace=False)
    assert not out.exists()
    owner = OutputDir(tmp_path / "old")
    owner.write_text("seeds.csv", "a\n")
    (tmp_path / "old" / "summary.json").write_text("{}")
    before = _snapshot(tmp_path / "old")
    with pytest.raises(UsageError, match="seeds.csv' exists from an earlier run; pass --force"):
        runner.check_outputs(tmp_path / "old", ["seeds.csv"], replace=False)
    runner.check_outputs(tmp_path / "old", ["seeds.csv"], replace=True)
    with pytest.raises(UsageError, match="summary.json' exists and was not written by asrn.*even with --force"):
        runner.check_outputs(tmp_path / "old", ["summary.json"], replace=True)
    assert _snapshot(tmp_path / "old") == before


def test_the_legacy_chunks_of_the_committed_dose_response_are_read_not_resumed():
    folder = REPO / "docs" / "results" / "dose-response"
    if not (folder / "dqn" / "manifest.json").is_file():
        pytest.skip("the committed dose-response is not in this checkout")
    store = ChunkStore.open(folder, "dqn")
    assert store.version == 1
    got = store.read("p0-0000", {"seeds": list(range(25)), "conditions": ["asrn"]})
    assert len(got["rows"]) == 25 and got["arrays"]["curves"].shape == (25, 2, 50)
    assert len(got["meta"]["code_sha256"]) == 64
    with pytest.raises(UsageError, match="earlier format.*--force"):
        ChunkStore(folder, "dqn", store.spec, CODE).check()


def test_sums_of_rows_are_exact_whatever_the_order():
    rows = [{"v": 1e16}, {"v": 1.0}, {"v": 1.0}]
    assert sum(r["v"] for r in rows) != sum(r["v"] for r in rows[::-1])  # a plain sum depends on the order
    assert runner.fsum_rows(rows, "v") == runner.fsum_rows(rows[::-1], "v") == 1e16 + 2
