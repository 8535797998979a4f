"""Integrity: a damaged or edited file is never taken for a good one.

A unit file that fails any check (its digest, its identity, its shape) counts as missing and its
unit reruns, so resuming gives the uninterrupted table byte for byte; a results table or a
manifest that does not match is refused by ``asrn report``, naming the file.
"""

from __future__ import annotations

import json
import shutil

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from asrn.sweep import read_results
from hardening_support import PROBE, cli, error_line, probe_sweep, run_in_process


@pytest.fixture
def finished(tmp_path_factory, monkeypatch):
    run_in_process(monkeypatch)
    base = tmp_path_factory.mktemp("finished")
    out = probe_sweep(base)
    return out, (out / "results.csv").read_bytes()


def _resume(out):
    spec = out.parent / "sweep.toml"
    return cli(["sweep", str(spec), "--out", str(out), "--resume", "--no-progress"])


def _unit(out, name="c0-s1.json"):
    return out / "units" / name


def _edit_json(path, edit):
    record = json.loads(path.read_text())
    edit(record)
    path.write_text(json.dumps(record))


def _set_result(record):
    record["result"]["mean"] = 123.0  # valid JSON, plausible, wrong


def _nan_result(record):
    record["result"]["mean"] = float("nan")


def _other_spec(record):
    from asrn.sweep.store import unit_digest

    record["spec_digest"] = "0" * 64
    record["digest"] = unit_digest(record)  # a whole record, but of another sweep


CORRUPTIONS = {
    "changed value": lambda p: _edit_json(p, _set_result),
    "NaN in the result": lambda p: _edit_json(p, _nan_result),
    "missing field": lambda p: _edit_json(p, lambda r: r.pop("status")),
    "missing digest": lambda p: _edit_json(p, lambda r: r.pop("digest")),
    "from another spec": lambda p: _edit_json(p, _other_spec),
    "NaN seed": lambda p: _edit_json(p, lambda r: r.update(seed=float("nan"))),
    "list instead of object": lambda p: p.write_text("[1, 2, 3]"),
    "result a list": lambda p: _edit_json(p, lambda r: r.update(result=[1, 2])),
    "deep nesting": lambda p: p.write_text("[" * 200_000 + "]" * 200_000),
    "truncated": lambda p: p.write_bytes(p.read_bytes()[:40]),
    "empty": lambda p: p.write_bytes(b""),
    "binary": lambda p: p.write_bytes(bytes(range(256))),
    "a number": lambda p: p.write_text("7"),
}


@pytest.mark.parametrize("how", list(CORRUPTIONS))
def test_a_damaged_unit_is_rerun_and_the_table_is_the_uninterrupted_one(finished, how):
    out, table = finished
    CORRUPTIONS[how](_unit(out))
    code, stdout, err = _resume(out)
    assert code == 0, err
    assert "5 already finished, 1 run" in stdout
    assert (out / "results.csv").read_bytes() == table
    assert json.loads(_unit(out).read_text())["status"] == "ok"


@pytest.mark.parametrize("kind", ["folder", "link"])
def test_something_else_in_place_of_a_unit_file_is_refused_by_name(finished, kind):
    out, _ = finished
    path = _unit(out)
    path.unlink()
    if kind == "folder":
        path.mkdir()
    else:
        path.symlink_to(out / "manifest.json")
    code, _, err = _resume(out)
    assert code == 2
    assert f"is a {kind}, not a unit file asrn wrote" in error_line(err) and "c0-s1.json" in err
    assert path.is_dir() if kind == "folder" else path.is_symlink()  # left as it was


def test_a_truncated_table_is_refused_and_rebuilt_after_moving_it_away(finished):
    out, table = finished
    (out / "results.csv").write_bytes(table[: len(table) // 2].rsplit(b"\n", 1)[0] + b"\n")
    code, _, err = cli(["report", str(out)])
    assert code == 2 and "does not match the manifest" in error_line(err)
    # resume refuses to overwrite a table changed since asrn wrote it ...
    code, _, err = _resume(out)
    assert code == 2 and "results.csv' was changed since asrn wrote it" in error_line(err)
    # ... and rebuilds it, identical, once it is moved away
    (out / "results.csv").rename(out.parent / "moved.csv")
    code, _, err = _resume(out)
    assert code == 0, err
    assert (out / "results.csv").read_bytes() == table


def test_text_in_a_float_column_is_named_by_file_row_and_column(finished):
    out, table = finished
    lines = table.decode().splitlines()
    header = lines[0].split(",")
    cells = lines[2].split(",")
    cells[header.index("mean")] = "oops"
    lines[2] = ",".join(cells)
    (out / "results.csv").write_text("\n".join(lines) + "\n")
    code, _, err = cli(["report", str(out)])
    assert code == 2
    assert "results.csv', row 3, column 'mean': 'oops' is not a float" in error_line(err)


MANIFEST_DAMAGE = {
    "format_version 99": (lambda m: m.update(format_version=99), "has format_version 99; this asrn reads version 1"),
    "spec edited": (lambda m: m["spec"]["params"].update(draws=6), "does not match spec_digest"),
    "spec a list": (lambda m: m.update(spec=[1]), "spec is missing or not a dict"),
    "columns garbage": (lambda m: m.update(columns={"mean": "complex"}), "columns is not a mapping"),
    "results garbage": (lambda m: m.update(results=[1]), "results is not a mapping"),
    "n_units wrong": (lambda m: m.update(n_units=7), "n_cells or n_units disagrees"),
    "seeds not ints": (lambda m: m["spec"].update(seeds=["a"]), "spec.seeds is not a list of integers"),
    "not a sweep": (lambda m: m.update(format="other"), "is not an asrn sweep manifest"),
}


@pytest.mark.parametrize("how", list(MANIFEST_DAMAGE))
def test_a_damaged_manifest_is_refused_by_report_and_resume(finished, how):
    out, _ = finished
    edit, message = MANIFEST_DAMAGE[how]
    _edit_json(out / "manifest.json", edit)
    for argv in (["report", str(out)], ["sweep", str(out.parent / "sweep.toml"), "--out", str(out), "--resume"]):
        code, _, err = cli(argv)
        assert code == 2 and message in error_line(err), err


@pytest.mark.parametrize("content", [b"", b"{", b"[]", b"\xff\xfe", b"[" * 100_000])
def test_an_unreadable_manifest_is_refused(finished, content):
    out, _ = finished
    (out / "manifest.json").write_bytes(content)
    code, _, err = cli(["report", str(out)])
    assert code == 2 and "manifest" in error_line(err)


def test_a_good_table_reads_back_exactly(finished):
    out, _ = finished
    rows, types = read_results(out)
    assert len(rows) == 6 and types["mean"] == "float"
    assert all(isinstance(r["mean"], float) for r in rows)


def test_an_unfinished_sweep_has_no_table_to_report(tmp_path, monkeypatch):
    run_in_process(monkeypatch)
    out = probe_sweep(tmp_path, PROBE.replace("draws = 5", "draws = 5\nfail_seed = 1"), expect=1)
    code, _, _ = cli(["report", str(out)])
    assert code == 0  # failed units are reported as such
    shutil.rmtree(out / "units")
    (out / "results.csv").unlink()
    code, _, err = cli(["report", str(out)])
    assert code == 2 and "has no results table yet" in error_line(err)


def _forge(out, edit_manifest, edit_table=lambda text: text):
    """A manifest and table edited together, their digests recomputed: what a forger would do."""
    import hashlib

    from asrn.sweep.spec import canonical_json

    manifest = json.loads((out / "manifest.json").read_text())
    edit_manifest(manifest)
    manifest["spec_digest"] = hashlib.sha256(canonical_json(manifest["spec"]).encode()).hexdigest()
    text = edit_table((out / "results.csv").read_text())
    (out / "results.csv").write_text(text)
    manifest["results"] = {"sha256": hashlib.sha256(text.encode()).hexdigest(), "rows": text.count("\n") - 1}
    (out / "manifest.json").write_text(json.dumps(manifest))


@pytest.mark.parametrize(
    ("edit_manifest", "edit_table", "message"),
    [
        (lambda m: m["columns"].pop("cell"), lambda t: t, "lacks the table's fixed columns"),
        (lambda m: m["columns"].update(seed="str"), lambda t: t, "lacks the table's fixed columns"),
        (lambda m: None, lambda t: t.replace(",ok,", ",maybe,", 1), "unit, cell, seed or status is missing"),
        (lambda m: None, lambda t: t.replace("c0-s0,0,0", "c0-s0,,0", 1), "unit, cell, seed or status is missing"),
        (lambda m: None, lambda t: t + "c9-s9,9\n", "row 8: 2 cells"),
    ],
)
def test_a_forged_manifest_and_table_cannot_crash_the_report(finished, edit_manifest, edit_table, message):
    out, _ = finished
    _forge(out, edit_manifest, edit_table)
    code, _, err = cli(["report", str(out)])
    assert code == 2 and message in error_line(err), err


# --------------------------------------------------------------------------------------------
# Fuzz: random unit records, tables and scheme states end in a refusal, never another exception
# --------------------------------------------------------------------------------------------

json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=12,
)


@settings(max_examples=300, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(["uid", "seed", "cell", "status", "result", "error", "digest", "params"]), json_values
    )
)
def test_random_unit_records_are_judged_without_an_exception(record):
    from asrn.sweep import parse_spec
    from asrn.sweep.store import unit_ok as _unit_ok

    spec = parse_spec({"experiment": "probe", "seeds": [0]})
    (unit,) = spec.units()
    assert _unit_ok(record, unit, "probe", spec.digest()) is False


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(max_size=300))
def test_random_tables_are_read_or_refused(tmp_path, text):
    import hashlib

    from asrn.sweep import SweepDirError, read_results

    root = tmp_path / "forged"
    if not (root / "manifest.json").exists():
        shutil.copytree(_clean_sweep(tmp_path), root)
    manifest = json.loads((root / "manifest.json").read_text())
    header = ",".join(manifest["columns"]) + "\n"
    data = (header + text).encode("utf-8", "surrogatepass")
    (root / "results.csv").write_bytes(data)
    manifest["results"] = {"sha256": hashlib.sha256(data).hexdigest(), "rows": (header + text).count("\n") - 1}
    (root / "manifest.json").write_text(json.dumps(manifest))
    try:
        read_results(root)
    except SweepDirError:
        pass


def _clean_sweep(tmp_path):
    from hardening_support import probe_sweep

    base = tmp_path / "clean"
    if not (base / "sweep" / "manifest.json").exists():
        base.mkdir(exist_ok=True)
        from asrn.sweep import backends

        real = backends.local
        backends.local = lambda e, units, w, *d: (
            (u, backends.execute_unit(e, u.params, u.seed, u.spawn_key)) for u in units
        )
        try:
            probe_sweep(base)
        finally:
            backends.local = real
    return base / "sweep"


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(["seen", "since_fit", "buffer_v", "buffer_r", "fit", "rng", "config", "noised"]), json_values)
def test_random_scheme_states_load_or_raise_a_value_error(key, value):
    import numpy as np

    from asrn.scheme import ASRN, ASRNConfig

    scheme = ASRN(ASRNConfig(calibration=20, n_bins=4), rng=np.random.default_rng(0))
    scheme(np.linspace(0.0, 1.0, 30), np.linspace(-1.0, 1.0, 30))
    state = json.loads(json.dumps(scheme.state_dict()))
    state[key] = value
    try:
        ASRN.from_state_dict(state)
    except ValueError:
        pass


def test_a_sweep_written_before_digests_resumes_without_rerunning_and_is_upgraded(finished):
    out, table = finished
    for path in (out / "units").glob("*.json"):
        _edit_json(path, lambda r: (r.pop("digest"), r.pop("spec_digest")))
    _edit_json(out / "manifest.json", lambda m: m.pop("results"))
    (out / ".asrn-written.json").unlink()
    (out / ".lock").write_text("")  # what the earlier version left beside its units
    code, _, err = cli(["report", str(out)])
    assert code == 2 and "earlier asrn that kept no digest of its table" in error_line(err)
    code, stdout, err = _resume(out)
    assert code == 0 and "6 already finished, 0 run" in stdout, err
    assert (out / "results.csv").read_bytes() == table
    assert all("digest" in json.loads(p.read_text()) for p in (out / "units").glob("*.json"))
    assert cli(["report", str(out)])[0] == 0
    _edit_json(_unit(out), lambda r: r.pop("digest"))  # now a current sweep: a file without digest reruns
    code, stdout, _ = _resume(out)
    assert code == 0 and "5 already finished, 1 run" in stdout
