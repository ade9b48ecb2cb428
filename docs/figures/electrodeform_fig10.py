"""§5.3, Fig. 10: diameters and half-cell force versus the applied potential, from the stored
benchmark run at the paper's resolution (written by benchmarks/coupled/electrodeform.py)."""
import json
from pathlib import Path

from rbc_ngs.plot import plot_fig10

RUN = (Path(__file__).resolve().parents[2] / "benchmarks" / "coupled" / "electrodeform_runs"
       / "paper_aitken_p2_h2.5.json")


def figure():
    return plot_fig10(json.loads(RUN.read_text()))
