"""The ecosystem's conventions: ``import asrn`` registers the Gymnasium ids and stays light,
``python -m asrn`` is ``asrn``, every experiment registers itself and is found by name in a
fresh process, fig 2's parameters have one definition, and the API docs name real modules."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import pytest

import asrn
from asrn.cli import main

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "stable_baselines3", "ray", "highway_env", "matplotlib", "jax", "flax", "optax", "gymnax")


def _python(*args: str, check: bool = False) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, check=check, cwd=ROOT)


def test_import_asrn_registers_the_gymnasium_ids_and_stays_light():
    code = (
        "import sys, gymnasium as gym, asrn; gym.register_envs(asrn);"
        "env = gym.make('asrn/BrokenArmedBandit-v0'); env.reset(seed=0); env.step(1);"
        "print(env.unwrapped.arms.sigma_left, env.unwrapped.arms.sigma_right);"
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = _python("-c", code, check=True).stdout.splitlines()
    assert out == ["0.0 10.0", ""]


def test_the_command_lines_help_stays_light_with_the_jax_engine_wired_in():
    code = (
        "import contextlib, io, sys, asrn.cli\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "    asrn.cli.main(['consultant', '--help'])\n"
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    assert _python("-c", code, check=True).stdout.splitlines() == [""]


def test_every_registered_env_id_is_made_after_import_asrn():
    code = (
        "import gymnasium as gym, asrn; from asrn.envs import ENV_IDS;"
        "print(all(i in gym.registry for i in ENV_IDS), len(ENV_IDS))"
    )
    ok, n = _python("-c", code, check=True).stdout.split()
    assert ok == "True" and int(n) >= 3


def test_python_m_asrn_is_the_asrn_command(capsys):
    out = _python("-m", "asrn", "--version", check=True).stdout
    assert out.strip() == f"asrn {asrn.__version__}"
    via_m = _python("-m", "asrn", "demo", "--smoke", check=True).stdout.splitlines()
    assert main(["demo", "--smoke"]) == 0
    direct = capsys.readouterr().out.splitlines()
    assert via_m[:-1] == direct[:-1] and len(direct) == 5  # the smoke note, then the wall time


@pytest.mark.parametrize("module", ["asrn", "asrn.cli"])
def test_python_m_bad_input_is_one_line_and_exit_2(module, tmp_path):
    res = _python("-m", module, "reproduce", "fig9", "--out", str(tmp_path / "o"))
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "unknown figure 'fig9'" in res.stderr and "Traceback" not in res.stderr


def test_usage_error_is_one_class():
    import asrn._io
    import asrn.cli
    import asrn.experiments.reproduce

    assert asrn.cli.UsageError is asrn._io.UsageError is asrn.experiments.reproduce.UsageError


def test_every_experiment_is_found_by_name_in_a_fresh_process():
    code = (
        "import sys; from asrn.experiments.registry import get_experiment;"
        "e = get_experiment('probe'); b = get_experiment('bandit');"
        "print(e.run(e.make_params({'draws': 3}), 7)['n'], b.defaults()['sigma_right']);"
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    assert _python("-c", code, check=True).stdout.splitlines() == ["3 10.0", ""]


def test_registration_api_stays_compatible():
    from asrn.experiments import registry
    from asrn.experiments.bandit import sweep
    from asrn.experiments.probe import ProbeParams, run_probe

    assert registry.BanditParams is sweep.BanditParams and registry.run_bandit is sweep.run_bandit
    assert registry.ProbeParams is ProbeParams and registry.run_probe is run_probe
    assert set(registry.EXPERIMENT_MODULES) <= set(registry.experiment_names())
    with pytest.raises(AttributeError):
        registry.NoSuchName  # noqa: B018
    with pytest.raises(ValueError, match="unknown experiment 'nope'"):
        registry.get_experiment("nope")


def test_probe_docstring_spec_is_a_valid_sweep(tmp_path):
    from asrn.experiments import probe
    from asrn.sweep.spec import parse_spec

    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    text = probe.__doc__.split("::")[1].split("\nand ")[0]
    spec = parse_spec(tomllib.loads(text))
    assert spec.experiment == "probe" and len(spec.units()) == 40 and spec.params == {"sleep": 0.05}


def test_fig2_parameters_have_one_definition():
    from asrn.envs.bandit import FIG2
    from asrn.experiments import demo
    from asrn.experiments.bandit.config import REFERENCE
    from asrn.experiments.bandit.sweep import BanditParams
    from asrn.learners.tabular import TabularConfig

    learner = {f: getattr(FIG2, f) for f in ("alpha", "gamma", "epsilon", "epsilon_decay")}
    arms = {f: getattr(FIG2, f) for f in ("mu_left", "sigma_left", "mu_right", "sigma_right")}
    assert {f: getattr(TabularConfig(), f) for f in learner} == learner
    assert {f: getattr(REFERENCE.fig2.learner, f) for f in learner} == learner
    assert {f: getattr(REFERENCE.fig2.arms, f) for f in arms} == arms
    params = BanditParams()
    assert {f: getattr(params, f) for f in (*learner, *arms)} == {**learner, **arms}
    assert (REFERENCE.fig2.agents, REFERENCE.fig2.pulls, REFERENCE.fig2.box) == (FIG2.agents, FIG2.pulls, FIG2.box)
    assert REFERENCE.fig2.asrn.calibration == FIG2.calibration(FIG2.pulls) == 1000
    assert demo.run_demo.__defaults__[1] == FIG2.pulls
    # They live with the bandit env (tests/envs/test_layering.py: no arrow back up); the old
    # module's name is an alias of the same object.
    with pytest.warns(DeprecationWarning):
        import asrn.experiments.bandit.fig2 as old

        old._warned.clear()
        assert old.FIG2 is FIG2
    assert [f.name for f in fields(FIG2)][:4] == list(arms)


OWN_MODULES = [
    "src/asrn/__init__.py",
    "src/asrn/__main__.py",
    "src/asrn/cli.py",
    "src/asrn/reporting.py",
    "src/asrn/experiments/demo.py",
    "src/asrn/experiments/probe.py",
    "src/asrn/experiments/registry.py",
    "src/asrn/experiments/reproduce.py",
    *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "src/asrn/experiments/bandit").glob("*.py")),
]


@pytest.mark.parametrize("path", OWN_MODULES)
def test_functions_are_short(path):
    tree = ast.parse((ROOT / path).read_text())
    long = [
        f"{n.name} ({n.end_lineno - n.lineno + 1} lines)"
        for n in ast.walk(tree)
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef) and n.end_lineno - n.lineno + 1 > 60
    ]
    assert not long


def _source(module: str) -> Path | None:
    base = ROOT / "src" / Path(*module.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def test_api_pages_name_real_objects_and_are_in_the_nav():
    pages = sorted((ROOT / "docs" / "api").glob("*.md"))
    assert {p.stem for p in pages} == {"scheme", "envs", "learners", "jax", "experiments", "sweeps", "stats", "cli"}
    names = [m for p in pages for m in re.findall(r"^::: ([\w.]+)", p.read_text(), flags=re.M)]
    assert len(names) > 30
    for name in names:  # read from the sources, as the docs build does: nothing heavy is imported
        if _source(name) is None:
            module, _, attr = name.rpartition(".")
            assert re.search(rf"^(class|def) {attr}\b", _source(module).read_text(), flags=re.M), name
    nav = (ROOT / "mkdocs.yml").read_text()
    assert all(f"api/{p.name}" in nav for p in pages)


@pytest.mark.deep
def test_the_deep_extra_gives_tensorboard_logs_and_sb3_contrib(tmp_path):
    pytest.importorskip("stable_baselines3")
    import sb3_contrib
    from stable_baselines3 import DQN

    model = DQN("MlpPolicy", "CartPole-v1", learning_starts=0, train_freq=8, seed=0, tensorboard_log=str(tmp_path))
    model.learn(64)
    assert list(tmp_path.rglob("events.out.tfevents.*"))
    assert hasattr(sb3_contrib, "QRDQN")
