"""The notebooks run top to bottom, 01 to 07 back to back in one kernel, as a user's long
session does (their own asserts check their numbers)."""

import os
import pathlib

import nbformat
import pytest

nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert [p.name[:2] for p in NOTEBOOKS] == ["01", "02", "03", "04", "05", "06", "07"]


# The kernel uses the test run's compilation cache (conftest.py): programs that the tests
# compiled already (the swing leg's solves, the optimality study's) load from it.
_SHARED_CACHE = """import os

import jax

jax.config.update("jax_compilation_cache_dir", os.environ["GAITGEO_TEST_RUN_CACHE"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
"""


def _back_to_back(paths):
    """One notebook with the cells of `paths` in order; each cell remembers its source."""
    session = nbformat.v4.new_notebook()
    setup = nbformat.v4.new_code_cell(_SHARED_CACHE)
    setup.metadata["source_notebook"] = "(test setup)"
    session.cells.append(setup)
    for path in paths:
        for cell in nbformat.read(path, as_version=4).cells:
            cell.metadata["source_notebook"] = path.name
            session.cells.append(cell)
    return session


# A cell's time limit guards against a hang; it is not a speed target (those are
# benchmarks). Notebook 05's optimality study takes 3 min alone on a slow 2-core machine
# and over 10 min there beside the other test worker.
CELL_TIMEOUT_S = 1800


def test_notebooks_execute_back_to_back_in_one_kernel(tmp_path):
    session = _back_to_back(NOTEBOOKS)
    client = nbclient.NotebookClient(
        session,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    )
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as e:
        cell = next(
            c
            for c in session.cells
            if any(o.get("output_type") == "error" for o in c.get("outputs", []))
        )
        pytest.fail(f"{cell.metadata['source_notebook']}: {e}")
    errors = [
        (c.metadata["source_notebook"], o)
        for c in session.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
        if o.get("output_type") == "error"
    ]
    assert not errors
