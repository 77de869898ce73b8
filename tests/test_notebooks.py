"""Every notebook in notebooks/ runs top to bottom at the tiny size (JAXPD_NOTEBOOK_SIZE=small)
without a cell error, and is stored without outputs.

The kernels share a persistent XLA compilation cache for the session (a temporary folder), so
a scene shape compiled by one notebook is not compiled again by the next."""

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


@pytest.fixture(scope="module")
def kernel_env(tmp_path_factory):
    env = {
        "JAXPD_NOTEBOOK_SIZE": "small",
        "JAX_COMPILATION_CACHE_DIR": str(tmp_path_factory.mktemp("xla_cache")),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
        "MPLBACKEND": "Agg",
    }
    with pytest.MonkeyPatch.context() as mp:
        for key, value in env.items():
            mp.setenv(key, value)
        yield


def test_there_are_notebooks():
    expected = {
        "quickstart.ipynb",
        "sobol.ipynb",
        "sweeps.ipynb",
        "calibration.ipynb",
        "adaptive_sobol.ipynb",
        "emulated_sobol.ipynb",
        "posterior.ipynb",
        "own_study.ipynb",
        "own_tissue.ipynb",
        "mechanisms.ipynb",
    }
    assert expected <= {p.name for p in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, kernel_env, tmp_path, monkeypatch):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert not cell.get("outputs") and cell.get("execution_count") is None, (
                f"{path.name} is stored with outputs; clear them before committing"
            )
    monkeypatch.setenv("JAXPD_NOTEBOOK_OUT", str(tmp_path / "out"))
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()  # raises CellExecutionError, naming the cell, if any cell errors
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    assert os.path.isdir(tmp_path / "out")
