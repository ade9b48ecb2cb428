"""What the benchmark scripts share: where they write (the committed places, or one folder given
by ``--out``), the writer of their part of a results page, repository-relative paths for the
files they commit, and the forward map linearised at the truth of the coverage studies.

The scripts are modules of the package ``benchmarks``; run them from the repository root as
``python -m benchmarks.TOPIC.NAME`` (benchmarks/README.md).
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from rbc_ngs.inverse.forward import ANALYTIC

ROOT = Path(__file__).resolve().parent.parent
#: the results pages, included by the pages of docs/validation/
PAGES = ROOT / "docs" / "validation" / "results"


def add_output_options(parser, quick: str = "the smallest run that exercises the whole script"):
    """``--quick`` (`quick` says what it runs) and ``--out DIR``, the same in every script: a
    smoke run (``make bench-smoke``) must not touch the committed pages and data."""
    parser.add_argument("--quick", action="store_true", help=quick)
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="write the results pages and data files into DIR (default: the "
                             "committed places, docs/validation/results/ and the script's folder)")


class Outputs:
    """Where a script writes: its results pages and data files in the committed places
    (``docs/validation/results/NAME.md``, files beside the script), or all in `out`. A committed
    file read as an input (stored runs) is :meth:`stored`, wherever the outputs go."""

    def __init__(self, script, out=None):
        self.here = Path(script).resolve().parent
        self.out = None if out is None else Path(out).resolve()
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)

    def page(self, name: str) -> Path:
        """The results page `name` (``NAME.md``); under `out` a copy of the committed page, so
        that a script that replaces its sections finds the others as they are."""
        committed = PAGES / f"{name}.md"
        if self.out is None:
            return committed
        path = self.out / committed.name
        if not path.exists() and committed.exists():
            shutil.copyfile(committed, path)
        return path

    def data(self, name) -> Path:
        """The data file or folder `name` (relative to the script's folder)."""
        if self.out is None:
            return self.here / name
        path = self.out / name
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def stored(self, name) -> Path:
        """The committed data file or folder `name` beside the script (an input)."""
        return self.here / name


def relative(path) -> str:
    """`path` as recorded in a committed file: relative to the repository (the package's data
    relative to the package's parent), so that no file records the machine that made it."""
    path = Path(path).resolve()
    import rbc_ngs

    for base in (ROOT, Path(rbc_ngs.__file__).resolve().parent.parent):
        if path.is_relative_to(base):
            return path.relative_to(base).as_posix()
    return str(path)


def write_results_section(page, lines: list[str], head: list[str] = ()) -> None:
    """Replace the section of the Markdown `page` whose heading line is ``lines[0]`` (up to the
    next level-2 heading) by `lines`, or append it: a benchmark's part of a shared results page,
    the other sections (and the page's text before them) kept. `head`, the page's title and
    introduction, starts a page that does not exist yet."""
    page = Path(page)
    text = page.read_text().rstrip("\n").split("\n") if page.exists() else list(head)
    start = next((i for i, line in enumerate(text) if line.rstrip() == lines[0]), None)
    if start is None:
        text += ([""] if text else []) + list(lines)
    else:
        end = next((i for i in range(start + 1, len(text)) if text[i].startswith("## ")),
                   len(text))
        text[start:end] = list(lines) + [""]
    page.write_text("\n".join(text).rstrip("\n") + "\n")


class Linearised:
    """The forward map d(ϑ*) + J(ϑ*)(ϑ − ϑ*) of `forward` at the fitted truth `x_true`: the
    coverage studies fit many noisy replicates, which a full refit per replicate (≈ 10 forward
    runs each) would make unaffordable (fits/inverse_coverage.py, fits/recovery_fit.py)."""

    jacobian_kind = ANALYTIC   # the linear map's own Jacobian, exact: no step test
    jacobian_method = "linearised at the truth (sensitivities)"

    def __init__(self, forward, x_true):
        self.x, self.d, self.J = x_true, forward.predict(x_true), forward.jacobian(x_true)
        self.membrane, self.electrical = forward.membrane, forward.electrical
        self.solves = self.cached = 0

    def predict(self, x):
        self.solves += 1
        return self.d + self.J @ (np.asarray(x) - self.x)

    def jacobian(self, x):
        return self.J
