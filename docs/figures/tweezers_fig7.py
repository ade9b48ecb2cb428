"""§5.2, Fig. 7: diameters of the stretched cell versus the bead force, from the stored benchmark
run (benchmarks/mechanics/tweezers_medium.json, written by benchmarks/mechanics/tweezers.py) and Mills et al. (2004)."""
import json
from pathlib import Path

from rbc_ngs.experiments.tweezers import load_mills2004
from rbc_ngs.plot import plot_fig7_diameters

RUN = Path(__file__).resolve().parents[2] / "benchmarks" / "mechanics" / "tweezers_medium.json"


def figure():
    return plot_fig7_diameters(json.loads(RUN.read_text()), load_mills2004())
