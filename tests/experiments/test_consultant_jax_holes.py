"""The JAX engine's commands keep the promises every other command keeps: the folder's lock, another
run's files replaced only with --force (both consultant engines), chunks of other code never
reused, size and memory refused up front, every check made before anything is created or
compiled, and the rows' numbers independent of --chunk."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jax")

from asrn._io import DirBusyError, OutputDir, UsageError, locked_dir  # noqa: E402
from asrn.cli import main  # noqa: E402
from asrn.experiments.consultant_jax import engine as engine_module  # noqa: E402
from asrn.experiments.consultant_jax.config import JaxConsultantConfig  # noqa: E402
from asrn.experiments.consultant_jax.experiment import run_consultant_jax  # noqa: E402
from asrn.experiments.dose_response.run import run_dose_response  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
POINTS = 8
VARIANTS = ["none", "uniform", "uniform-matched", "asrn"]


class FakeProgram:
    def __init__(self, engine: FakeEngine, batch: int):
        self.engine, self.batch = engine, batch

    def run(self, seeds, noise):
        self.engine.calls += 1
        self.engine.batches.append(len(seeds))
        assert len(seeds) == len(noise) == self.batch
        out = {k: [] for k in ("score", "td_boring", "td_interesting", "interesting_share")}
        noised, var = [], []
        for s, (a, u, w, _, _) in zip(seeds, noise, strict=True):
            rng = np.random.default_rng([int(s), 7])
            base = rng.uniform(0.1, 0.9)
            out["score"].append(round(float(np.clip(base + 0.1 * a - 0.05 * u - w, 0, 1)), 3))
            out["td_boring"].append(rng.random(POINTS))
            out["td_interesting"].append(rng.random(POINTS))
            out["interesting_share"].append(base)
            # what a scheme in the apply phase reports for every condition (none's noise is 0)
            noised.append(100)
            var.append(100 * (2.0 * a + u + w) ** 2 + rng.random() * 1e-3 * (a > 0))
        res = {k: np.array(v, dtype=np.float64) for k, v in out.items()}
        res["asrn_noised"] = np.array(noised)
        res["asrn_noise_var_sum"] = np.array(var, dtype=np.float64)
        res["asrn_calibrated"] = np.ones(len(seeds), dtype=bool)
        return res


class FakeEngine:
    def __init__(self, code: str = "a" * 64, bytes_per_run: int = 0):
        self.calls, self.programs, self.batches = 0, 0, []
        self.code, self.bytes_per_run = code, bytes_per_run

    def describe(self, config):
        return {
            "engine": "fake",
            "agent": {"learning_rate": 1e-3, "steps": config.steps},
            "scheme": {"calibration": 10},
        }

    def program(self, config, batch):
        self.programs += 1
        return FakeProgram(self, batch)

    def code_files(self, config):
        return {"asrn.jax.fake": self.code}

    def estimate_bytes(self, config, batch):
        return 2**20 + batch * self.bytes_per_run


def _config(**kw):
    return JaxConsultantConfig(**{"smoke": True, "chunk": 2, **kw})


def _snapshot(path: Path) -> dict[str, bytes]:
    return {p.relative_to(path).as_posix(): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def _jax_run(out, engine=None, variants=("none", "asrn"), seeds=3, **kw):
    engine = FakeEngine() if engine is None else engine
    return run_consultant_jax(out, _config(), list(variants), seeds=seeds, engine=engine, progress=False, **kw)


# --------------------------------------------------------------------------------------------
# No lock
# --------------------------------------------------------------------------------------------


def test_a_jax_run_is_refused_while_another_command_holds_the_folder(tmp_path):
    engine = FakeEngine()
    with locked_dir(tmp_path, command="asrn study many-boring"):
        with pytest.raises(DirBusyError, match="in use by asrn study many-boring"):
            _jax_run(tmp_path, engine)
        with pytest.raises(DirBusyError, match="in use by asrn study many-boring"):
            _jax_run(tmp_path, engine, force=True)  # --force replaces files, never another command's run
        with pytest.raises(DirBusyError, match="in use by asrn study"):
            run_dose_response(tmp_path, ["dqn"], seeds=2, chunk=2, smoke=True, engine=engine, progress=False)
    assert not (tmp_path / "jax").exists() and not (tmp_path / "dqn").exists()
    assert engine.calls == 0 and not (tmp_path / "seeds.csv").exists()


# --------------------------------------------------------------------------------------------
# Another run's files
# --------------------------------------------------------------------------------------------


def test_a_jax_run_into_an_sb3_runs_folder_is_refused_without_force(tmp_path):
    sb3 = tmp_path / "consultant-dqn"
    shutil.copytree(REPO / "docs" / "results" / "consultant-dqn", sb3)
    before = _snapshot(sb3)
    engine = FakeEngine()
    with pytest.raises(UsageError, match="run.json' exists from an earlier run; pass --force"):
        _jax_run(sb3, engine)
    assert engine.programs == 0 and _snapshot(sb3) == before  # nothing computed, nothing written
    _jax_run(sb3, engine, force=True)  # --force replaces what the SB3 run wrote, nothing else
    assert json.loads((sb3 / "run.json").read_text())["engine"] == "jax"
    assert (sb3 / "sweep" / "manifest.json").read_bytes() == before["sweep/manifest.json"]


def test_an_sb3_run_into_a_jax_runs_folder_is_refused_without_force(tmp_path):
    pytest.importorskip("stable_baselines3")
    from asrn.experiments.consultant.config import ConsultantConfig
    from asrn.experiments.consultant.experiment import run_consultant

    _jax_run(tmp_path)
    before = _snapshot(tmp_path)
    with pytest.raises(UsageError, match="exists from an earlier run; pass --force"):
        run_consultant(tmp_path, ConsultantConfig(smoke=True), ["none"], seeds=1, progress=False)
    assert _snapshot(tmp_path) == before
    assert not (tmp_path / "sweep").exists()  # refused before any run


def test_a_rerun_of_the_same_study_replaces_its_own_files_without_force(tmp_path):
    _jax_run(tmp_path)
    engine = FakeEngine()
    _jax_run(tmp_path, engine)
    assert engine.calls == 0  # every chunk on disk
    with pytest.raises(UsageError, match="other settings .it differs in seeds.count.*--force"):
        _jax_run(tmp_path, seeds=4)


# --------------------------------------------------------------------------------------------
# Resume across code versions
# --------------------------------------------------------------------------------------------


def test_chunks_of_other_code_are_refused_on_resume_and_recomputed_with_force(tmp_path):
    _jax_run(tmp_path, FakeEngine(code="a" * 64), variants=VARIANTS, seeds=4)
    before = _snapshot(tmp_path)
    new = FakeEngine(code="b" * 64)
    with pytest.raises(UsageError, match=r"other code \(asrn\.jax\.fake changed since\).*--force"):
        _jax_run(tmp_path, new, variants=VARIANTS, seeds=4)
    assert new.programs == 0 and _snapshot(tmp_path) == before
    _jax_run(tmp_path, new, variants=VARIANTS, seeds=4, force=True)
    assert new.calls == 4  # every chunk recomputed: 2 of phase 0, 2 of phase 1
    run = json.loads((tmp_path / "run.json").read_text())
    assert len(run["code_sha256"]) == 1  # one code, never a mix


def test_a_resumed_dose_response_of_other_code_is_refused(tmp_path):
    run_dose_response(tmp_path, ["dqn"], seeds=2, chunk=2, smoke=True, engine=FakeEngine(), progress=False)
    with pytest.raises(UsageError, match=r"/dqn' holds chunks computed by other code"):
        run_dose_response(tmp_path, ["dqn"], seeds=2, chunk=2, smoke=True, engine=FakeEngine("c" * 64), progress=False)


# --------------------------------------------------------------------------------------------
# Size and memory
# --------------------------------------------------------------------------------------------


def test_too_many_runs_are_refused_before_any_seed_is_laid_out(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(UsageError, match=r"--seeds 1000000000 x 2 condition\(s\).*at most --seeds 50000"):
        _jax_run(out, seeds=10**9)
    assert not out.exists()


def test_chunks_are_never_padded_beyond_the_seeds_asked_for(tmp_path):
    engine = FakeEngine()
    run_consultant_jax(tmp_path / "a", _config(chunk=100000), ["none", "uniform", "asrn"], seeds=1, engine=engine,
                       progress=False)  # fmt: skip
    assert engine.batches == [3]  # one seed, three conditions: three runs, not 300000
    engine = FakeEngine()
    run_consultant_jax(tmp_path / "b", _config(chunk=50), ["none", "uniform", "asrn"], seeds=2, engine=engine,
                       progress=False)  # fmt: skip
    assert engine.batches == [6]


def test_a_batch_larger_than_memory_is_refused_with_the_largest_chunk_that_fits(tmp_path):
    out = tmp_path / "out"
    engine = FakeEngine(bytes_per_run=2**50)  # a PiB a run: not even one fits
    with pytest.raises(UsageError, match="a batch of 4 runs needs about .* not even --chunk 1 fits"):
        _jax_run(out, engine, seeds=2)
    from asrn._validate import available_memory

    per_run = int(available_memory() * 0.9 / 4.5)  # 4 runs fit, 5 do not: --chunk 2 of 2 conditions
    engine = FakeEngine(bytes_per_run=per_run)
    with pytest.raises(UsageError, match="a batch of 20 runs .* the largest that fits is --chunk 2$"):
        run_consultant_jax(out, _config(chunk=10), ["none", "asrn"], seeds=10, engine=engine, progress=False)
    assert engine.programs == 0 and not out.exists()


def test_a_long_run_is_refused_counting_the_schemes_calibration_buffer(tmp_path, monkeypatch):
    """--steps 10**9: ASRN's K is a tenth of 8e9 learned transitions, a calibration buffer of about 13 GB
    a run, which XLA once failed to allocate (78 GB for 6 runs) after the compile; refused before it."""
    pytest.importorskip("asrn.jax.dqn")
    from asrn.experiments.consultant_jax.chunks import batch_bytes
    from asrn.jax import runner

    monkeypatch.setattr(runner, "available_memory", lambda: 64 * 2**30)
    monkeypatch.setattr(engine_module.JaxEngine, "program", lambda *a: pytest.fail("compiled"))
    out = tmp_path / "out"
    long = JaxConsultantConfig(smoke=True, steps=10**9)
    with pytest.raises(UsageError, match=r"a batch of 8 runs needs about .* the largest that fits is --chunk 2$"):
        run_consultant_jax(out, long, ["none", "asrn"], seeds=4, progress=False)
    assert not out.exists()
    engine = engine_module.JaxEngine()
    calibration = engine.calibration(long, engine.agent_config(long))
    assert batch_bytes(engine, long)(6) >= 6 * 16 * calibration  # K float32 updates and rewards, sorted
    ppo = JaxConsultantConfig(algo="ppo", smoke=True, steps=10**9)  # one run per call: one buffer at a time
    ppo_k = engine.calibration(ppo, engine.agent_config(ppo))
    assert batch_bytes(engine, ppo)(50) == batch_bytes(engine, ppo)(1) >= 16 * ppo_k


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_the_engines_own_estimate_counts_the_schemes_calibration_buffer(algo):
    """JaxEngine.estimate_bytes passes ASRN's K to the agent's estimate: at --steps 10**9 its
    calibration buffer (16 bytes a transition of K, per run a call trains) is in the engine's number."""
    pytest.importorskip("asrn.jax.dqn")
    engine = engine_module.JaxEngine()
    config = JaxConsultantConfig(algo=algo, smoke=True, steps=10**9)
    agent = engine.agent_config(config)
    k = engine.calibration(config, agent)
    module = engine._agent_module(algo)
    without = engine_module.FIXED_BYTES + module.estimate_bytes(agent, (config.n_features,), 2, 1)
    assert engine.estimate_bytes(config, 1) >= without + 16 * k


# --------------------------------------------------------------------------------------------
# Silent or late
# --------------------------------------------------------------------------------------------


def test_options_the_dose_response_does_not_take_are_refused_not_ignored(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(engine_module, "JaxEngine", FakeEngine)
    monkeypatch.setenv("XLA_FLAGS", "")
    base = ["consultant", "--engine", "jax", "--dose-response", "dqn", "--smoke", "--seeds", "2", "--no-progress"]
    for extra, name in ((["--noise-timing", "store"], "--noise-timing"), (["--variant", "asrn"], "--variant"),
                        (["--algo", "ppo"], "--algo")):  # fmt: skip
        out = tmp_path / name.strip("-")
        assert main([*base, *extra, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert name in err and "dose-response" in err and len(err.strip().splitlines()) == 1
        assert not out.exists()
    assert main([*base, "--report-only", "--out", str(tmp_path / "r")]) == 2
    assert "--seeds" in capsys.readouterr().err


def test_a_stale_cross_check_goes_with_the_summary_it_described(tmp_path):
    sb3 = tmp_path / "sb3"
    sb3.mkdir()
    (sb3 / "run.json").write_text(json.dumps({"experiment": "consultant", "algo": "dqn", "config": {}}))
    (sb3 / "seeds.csv").write_text("seed,variant,score,success\n0,none,0.9,True\n1,asrn,0.2,False\n")
    out = tmp_path / "dose"
    kw = {"seeds": 2, "chunk": 2, "smoke": True, "progress": False}
    run_dose_response(out, ["dqn"], engine=FakeEngine(), compare=[sb3], **kw)
    assert (out / "cross-check.md").is_file() and (out / "cross-check.json").is_file()
    summary = run_dose_response(out, ["dqn"], engine=FakeEngine(), **kw)
    assert not (out / "cross-check.md").exists() and not (out / "cross-check.json").exists()
    assert "cross_check" not in summary


@pytest.mark.parametrize("case", ["foreign", "foreign-force", "edited", "linked"])
def test_a_foreign_edited_or_linked_chunk_is_refused_before_any_compile(tmp_path, case):
    out = tmp_path / "out"
    _jax_run(out, seeds=4)
    chunks = out / "jax" / "chunks"
    seeds, force = 4, False
    if case == "foreign":  # a user's file where a missing chunk of this study goes
        for ext in (".json", ".npz"):
            OutputDir(out).remove(f"jax/chunks/p0-0001{ext}")
        (chunks / "p0-0001.npz").write_bytes(b"mine")
        match = "p0-0001.npz' was not written by asrn"
    elif case == "foreign-force":  # --force discards the study's chunks, never a user's file
        (chunks / "p0-0002.json").write_text("{}")
        seeds, force, match = 6, True, "p0-0002.json' was not written by asrn"
    elif case == "edited":
        p = chunks / "p0-0001.json"
        p.write_text(p.read_text().replace('"n_runs": 1', '"n_runs": 2', 1))
        match = "p0-0001.json' was not written by asrn, or was changed since"
    else:
        target = tmp_path / "elsewhere"
        shutil.move(chunks, target)
        chunks.symlink_to(target)
        match = "chunks' is a symbolic link"
    before = _snapshot(out)
    engine = FakeEngine()
    with pytest.raises(UsageError, match=match):
        _jax_run(out, engine, seeds=seeds, force=force)
    assert engine.programs == 0 and _snapshot(out) == before  # no compile, no orphan file


def test_a_malformed_compare_folder_is_refused_in_one_line_before_any_run(tmp_path):
    cases = {
        "list": ("[1, 2]", "seed,variant,score,success\n0,none,0.5,True\n", "not an SB3 consultant folder"),
        "no-algo": ('{"experiment": "consultant"}', "seed,variant,score,success\n", "algo must be one of"),
        "no-score": ('{"experiment": "consultant", "algo": "dqn"}', "seed,variant\n0,none\n", "line 2: no score"),
        "bad-cell": ('{"experiment": "consultant", "algo": "dqn"}', "seed,variant,score,success\nx,none,0.5,True\n",
                     "line 2: seed 'x'"),
    }  # fmt: skip
    engine = FakeEngine()
    for name, (run, rows, match) in cases.items():
        sb3 = tmp_path / name
        sb3.mkdir()
        (sb3 / "run.json").write_text(run)
        (sb3 / "seeds.csv").write_text(rows)
        with pytest.raises(UsageError, match=match):
            run_dose_response(tmp_path / "out", ["dqn"], seeds=2, chunk=2, smoke=True, engine=engine, compare=[sb3])
    assert engine.calls == 0 and not (tmp_path / "out").exists()


def test_the_sweep_entry_takes_independent_seeding_and_refuses_seeds_it_cannot_take():
    from asrn.experiments.consultant_jax.sweep import JaxConsultantParams, key_seed, run_consultant_jax_unit
    from asrn.sweep.spec import parse_spec

    ss = np.random.SeedSequence(5, spawn_key=(3,))
    assert 0 <= key_seed(ss) < 2**32 and key_seed(ss) == key_seed(np.random.SeedSequence(5, spawn_key=(3,)))
    unit = run_consultant_jax_unit(JaxConsultantParams(smoke=True, variant="none"), ss, engine=FakeEngine())
    assert 0 <= unit["score"] <= 1
    spec = {"experiment": "consultant-jax", "params": {"smoke": True}, "grid": {"variant": ["none"]}}
    with pytest.raises(ValueError, match=r"takes seeds in \[0, 2\*\*32\)"):
        parse_spec({**spec, "seeds": [2**32]})
    assert len(parse_spec({**spec, "seeds": [2**32], "seeding": "independent"}).units()) == 1
    assert len(parse_spec({**spec, "seeds": [2**32 - 1]}).units()) == 1


def test_a_refused_command_creates_nothing(tmp_path, capsys):
    out = tmp_path / "new"
    argv = ["consultant", "--engine", "jax", "--seeds", "2", "--seed-start", str(2**32 - 1), "--out", str(out)]
    assert main(argv) == 2 and "2**32" in capsys.readouterr().err
    assert main(["consultant", "--engine", "jax", "--variant", "qrdqn", "--out", str(out)]) == 2
    with pytest.raises(UsageError):
        _jax_run(out, variants=["uniform-matched"])
    assert not out.exists()


@pytest.mark.parametrize("start", ["-1", str(2**40), str(2**63)])
def test_a_seed_start_out_of_range_names_the_range_the_jax_engine_takes(tmp_path, capsys, start):
    out = tmp_path / "new"
    assert main(["consultant", "--engine", "jax", "--seeds", "2", "--seed-start", start, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--seed-start must be an integer in [0, 2**32)" in err and "2**63" not in err
    assert not out.exists()


@pytest.mark.parametrize(("argv", "least"), [(["--steps", "1"], 50), (["--steps", "3", "--smoke"], 8)])
def test_too_few_steps_for_the_curves_name_the_option_the_command_line_offers(tmp_path, capsys, argv, least):
    out = tmp_path / "new"
    assert main(["consultant", "--engine", "jax", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--steps must be at least {least} (curve_points: the points of the TD-loss curves), got" in err
    assert not out.exists()
    assert JaxConsultantConfig(steps=50).curve_points == JaxConsultantConfig().curve_points == 50


def test_without_the_jax_extra_the_command_says_so_in_one_line(tmp_path):
    out = tmp_path / "out"
    code = (
        "import sys\n"
        "for m in ('jax', 'flax', 'optax'):\n"
        "    sys.modules[m] = None  # as if the extra were not installed\n"
        "from asrn.cli import main\n"
        f"sys.exit(main(['consultant', '--engine', 'jax', '--smoke', '--out', {os.fspath(out)!r}]))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.fspath(REPO / "src")}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [
        "asrn consultant: error: the JAX engine needs jax, flax, optax: pip install 'asrn[jax]'"
    ]
    assert not out.exists()


def test_without_the_jax_extra_the_sweep_entry_names_it():
    code = (
        "import sys\n"
        "for m in ('jax', 'flax', 'optax'):\n"
        "    sys.modules[m] = None\n"
        "from asrn.experiments.registry import get_experiment\n"
        "try:\n"
        "    get_experiment('consultant-jax')\n"
        "except ValueError as err:\n"
        "    print(err)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.fspath(REPO / "src")}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stderr
    assert "consultant-jax" in res.stdout and "pip install 'asrn[jax]'" in res.stdout


FLOAT32_CASES = [("--sigma", "1e39", "sigma_interesting"), ("--mu-boring", "-1e39", "mu_boring"),
                 ("--sigma", "1e-40", "sigma_interesting")]  # fmt: skip


@pytest.mark.parametrize("option, value, name", FLOAT32_CASES)
def test_settings_float32_cannot_hold_are_refused_by_name_before_anything(tmp_path, monkeypatch, capsys, option, value,
                                                                         name):  # fmt: skip
    """--sigma 1e39 once trained on infinite rewards and wrote scores of 0 with exit status 0."""
    monkeypatch.setattr(engine_module, "JaxEngine", FakeEngine)
    monkeypatch.setenv("XLA_FLAGS", "")
    out = tmp_path / "out"
    base = ["consultant", "--engine", "jax", "--smoke", "--seeds", "1", "--no-progress", "--out", str(out)]
    assert main([*base, f"{option}={value}"]) == 2
    err = capsys.readouterr().err
    assert f"{name} = {float(value):g} does not fit float32" in err and len(err.strip().splitlines()) == 1
    engine = FakeEngine()
    with pytest.raises(UsageError, match="sigma_interesting = 1e\\+39 does not fit float32"):
        run_dose_response(out, ["dqn"], seeds=2, chunk=2, smoke=True, engine=engine, sigma=1e39, progress=False)
    assert engine.programs == 0 and not out.exists()
    from asrn.sweep.spec import parse_spec

    spec = {"experiment": "consultant-jax", "seeds": [0], "grid": {"variant": ["none"]}}
    with pytest.raises(ValueError, match="mu_interesting = 1e\\+39 does not fit float32"):
        parse_spec({**spec, "params": {"smoke": True, "mu_interesting": 1e39}}).units()
    assert main([*base, "--sigma", "3e38"]) == 0  # float32's largest magnitudes are taken


def test_amounts_whose_noise_float32_cannot_hold_are_refused_by_name(tmp_path):
    """--amounts 1 1e39 once ran asrn and uniform with infinite noise and wrote scores of 0."""
    engine = FakeEngine()
    kw = {"seeds": 2, "chunk": 2, "smoke": True, "progress": False}
    out = tmp_path / "out"
    with pytest.raises(UsageError, match=r"^asrn@1e\+39: asrn_scale = 1e\+39 does not fit float32"):
        run_dose_response(out, ["dqn"], engine=engine, amounts=[0, 1, 1e39], **kw)
    assert engine.programs == 0 and not out.exists()
    # An amount times the sigma measured from the asrn runs (2 here): refused before the phase runs.
    with pytest.raises(UsageError, match=r"uniform-matched@3e\+38: uniform_sigma = 6(\.\d+)?e\+38 does not fit"):
        run_dose_response(out, ["dqn"], engine=engine, amounts=[1, 3e38], **kw)
    assert sorted(p.name for p in (out / "dqn" / "chunks").iterdir()) == ["p0-0000.json", "p0-0000.npz"]
    from asrn.sweep.spec import parse_spec

    spec = {"experiment": "consultant-jax", "seeds": [0], "params": {"smoke": True}}
    with pytest.raises(ValueError, match=r"uniform@4e\+39: always_sigma = 4e\+38 does not fit float32"):
        parse_spec({**spec, "grid": {"variant": ["uniform"], "amount": [4e39]}}).units()
    assert len(parse_spec({**spec, "grid": {"variant": ["uniform"], "amount": [4e38]}}).units()) == 1  # 4e37
    with pytest.raises(ValueError, match=r"uniform-matched@1e\+38: uniform_sigma = 1e\+39 does not fit float32"):
        parse_spec({**spec, "params": {"smoke": True, "matched_sigma": 10.0},
                    "grid": {"variant": ["uniform-matched"], "amount": [1e38]}}).units()  # fmt: skip


# --------------------------------------------------------------------------------------------
# Numbers that depend on the chunk
# --------------------------------------------------------------------------------------------


def test_the_rows_and_sigma_matched_do_not_depend_on_the_chunk(tmp_path):
    for chunk in (1, 3):
        run_consultant_jax(tmp_path / str(chunk), _config(chunk=chunk), VARIANTS, seeds=5, engine=FakeEngine(),
                           progress=False)  # fmt: skip
    assert (tmp_path / "1" / "seeds.csv").read_bytes() == (tmp_path / "3" / "seeds.csv").read_bytes()
    one, three = (json.loads((tmp_path / c / "matched_sigma.json").read_text()) for c in ("1", "3"))
    assert one["matched_sigma"] == three["matched_sigma"]


def test_none_rows_say_what_the_sb3_engine_says_no_asrn_noise(tmp_path):
    _jax_run(tmp_path, variants=["none", "uniform", "asrn"])
    import csv

    with open(tmp_path / "seeds.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        fields = (r["asrn_calibrated"], r["asrn_noised"], r["asrn_noise_var_sum"], r["asrn_noise_rms"])
        if r["variant"] == "asrn":
            assert fields[:2] == ("True", "100") and float(fields[3]) > 0
        else:  # the scheme's counters of a run without ASRN's noise are not ASRN's noise
            assert fields == ("False", "0", "0.0", "nan"), r["variant"]


def test_the_real_engine_gives_the_same_noise_sums_whatever_the_chunk(tmp_path):
    pytest.importorskip("asrn.jax.dqn")
    sums = {}
    for chunk in (1, 3):
        out = tmp_path / str(chunk)
        run_consultant_jax(out, _config(chunk=chunk), ["none", "asrn"], seeds=3, progress=False)
        with open(out / "seeds.csv", newline="") as fh:
            import csv

            sums[chunk] = [(r["variant"], r["seed"], r["score"], r["asrn_noise_var_sum"]) for r in csv.DictReader(fh)]
    assert sums[1] == sums[3]
