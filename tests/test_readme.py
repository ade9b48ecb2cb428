"""The Python examples of the README and of the documentation's API walk-through (docs/python.md)
run as written (so neither rots)."""
import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _run_python_blocks(path: Path, minimum: int) -> dict:
    blocks = re.findall(r"```python\n(.*?)```", path.read_text(), re.S)
    assert len(blocks) >= minimum, path
    namespace = {}
    exec(compile("\n".join(blocks), str(path), "exec"), namespace)  # one script, in order
    return namespace


def test_readme_example_runs():
    namespace = _run_python_blocks(ROOT / "README.md", 1)
    force = namespace["force"]
    # the paper's 231 pN (§5.1) carries its COMSOL traction error, 2.1e-2: agree to 1 %
    assert abs(force[0] - 231e-12) < 0.01 * 231e-12
    assert np.all(np.abs(force[1:]) < 1e-9 * force[0])  # the ellipsoid's mirror symmetry


def test_python_api_examples_run():
    namespace = _run_python_blocks(ROOT / "docs" / "python.md", 5)
    assert namespace["u"].shape == namespace["cell"].vertices.shape
    assert namespace["f"].shape == namespace["surf"].vertices.shape
    assert namespace["F"].shape == (3,) and namespace["F"][0] > 0  # the half x > 0 pulled outwards
    steps = namespace["result"]["steps"]
    assert steps[0]["force_N"] == 0 and steps[-1]["axial_m"] > steps[0]["axial_m"]  # stretched
