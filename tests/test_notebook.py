"""The example notebook runs from top to bottom at its tiny size (``ASRN_NOTEBOOK_SIZE=tiny``), as CI
runs it, and draws what it says: fig 2 with its bands and the DQN's curves with theirs."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "examples" / "asrn_notebook.ipynb"

pytestmark = [pytest.mark.deep, pytest.mark.slow]


def test_the_notebook_is_committed_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)


def test_the_notebook_runs_at_its_tiny_size(tmp_path, monkeypatch):
    monkeypatch.setenv("ASRN_NOTEBOOK_SIZE", "tiny")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()  # raises CellExecutionError, with the cell and its traceback, if a cell fails
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream" and o.name == "stdout")
    assert "size tiny" in text and "final fraction choosing right, with asrn" in text
    assert "uniform-matched sigma" in text
    for variant in ("none", "asrn", "uniform-matched"):
        assert any(line.startswith(variant + " ") for line in text.splitlines()), variant
    images = [o for o in outputs if o.output_type == "display_data" and "image/png" in o.data]
    assert len(images) == 2  # fig 2 and the DQN's curves
    assert not [o for o in outputs if o.output_type == "error"]


def test_the_size_must_be_named(tmp_path, monkeypatch):
    monkeypatch.setenv("ASRN_NOTEBOOK_SIZE", "huge")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nb.cells = nb.cells[:2]  # the settings cell alone
    client = nbclient.NotebookClient(
        nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    with pytest.raises(nbclient.exceptions.CellExecutionError, match="ASRN_NOTEBOOK_SIZE must be 'full' or 'tiny'"):
        client.execute()
