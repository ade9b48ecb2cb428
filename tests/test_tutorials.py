"""Every tutorial notebook executes without error (quick settings inside each notebook).

The documentation build executes them (fixture `docs_build`, myst-nb); this checks each executed
notebook in the build's cache, so a notebook runs once per test session.
"""
from pathlib import Path

import nbformat
import pytest
from jupyter_cache import get_cache

from conftest import DOCS, NOTEBOOK_CACHE

TUTORIALS = sorted((Path(__file__).resolve().parent.parent / "tutorials").glob("*.ipynb"))


@pytest.mark.parametrize("path", TUTORIALS, ids=[p.name for p in TUTORIALS])
def test_tutorial_executes(path, docs_build):
    cache = get_cache(NOTEBOOK_CACHE)
    try:  # only a notebook that ran without error is cached (by the hash of its code cells)
        record = cache.match_cache_notebook(nbformat.read(path, as_version=4))
    except KeyError:
        try:
            traceback = cache.get_project_record(str(DOCS / "tutorials" / path.name)).traceback
        except KeyError:
            traceback = "not executed by the documentation build"
        pytest.fail(f"{path.name} failed:\n{traceback}\n{docs_build.stderr[-3000:]}")
    code = [c for c in cache.get_cache_bundle(record.pk).nb.cells if c.cell_type == "code"]
    assert code and all(cell.execution_count for cell in code)
    assert not [o for cell in code for o in cell.outputs if o.output_type == "error"]
