"""The heterogeneity of a random spectrin network (issue item 4): how much the tweezers diameters
(§5.2) and the 34 kV/m electro-deformation at 500 kHz (§5.3) of one cell vary with the draw of
its network.

The two shipped studies ``network_tweezers`` and ``network_eds`` (rbc_ngs/data/studies/) sweep
``membrane.network_seed`` over 8 seeds at ``membrane.network_cv`` 0.1 and 0.3 with one
correlation length, 2 µm (the link contour length a shifted log-normal,
:mod:`rbc_ngs.mechanics.network`), at ``coarse`` on the full cell. This script runs them
(through :func:`rbc_ngs.study.run`, one worker; the point records kept in
network_heterogeneity_runs/ beside it, so an interrupted run resumes), runs the regular network
under the same settings as the reference, and writes the mean ± standard deviation over the
seeds per CV — the tweezers diameters at 100 and 200 pN, the electro-deformation's axial
stretch, deformation index, half-cell force and diameters — to network_heterogeneity.json
beside it (read by the docs figure, docs/figures/network_heterogeneity.py) and to
docs/validation/results/membrane_laws.md (its section "A random spectrin network").

    python -m benchmarks.mechanics.network_heterogeneity [--quick] [--out DIR]

``--quick``: 2 seeds at CV 0.3, the tweezers in 2 load steps.
"""
from __future__ import annotations

import argparse
import json
import os
import tomllib

import numpy as np

from benchmarks.common import Outputs, add_output_options, write_results_section
from rbc_ngs import config, registry, study
from rbc_ngs.io import write_json

STUDIES = ("network_tweezers", "network_eds")
FORCES_PN = (100.0, 200.0)
#: The electro-deformation's outputs in the table (name, label, scale to the shown unit).
EDS_ROWS = (("axial_stretch", "axial stretch", 1.0), ("deformation_index", "deformation index", 1.0),
            ("half_force_x_N", "half-cell force (pN)", 1e12), ("axial_m", "axial (µm)", 1e6),
            ("transverse_m", "transverse (µm)", 1e6), ("polar_m", "polar (µm)", 1e6))
CV, SEED = "membrane.network_cv", "membrane.network_seed"


def spec(name: str, quick: bool) -> dict:
    """The shipped study `name` as a mapping; `quick`: 2 seeds at the larger CV, 2 load steps."""
    with open(study.shipped(name), "rb") as f:
        spec = tomllib.load(f)
    if quick:
        spec["grid"] = {"membrane": {"network_cv": [0.3], "network_seed": [1, 2]}}
        if spec["experiment"] == "tweezers":
            spec["base"]["steps"] = 2
    return spec


def regular(spec: dict, path) -> dict:
    """The result of the study's base settings with the regular network (the reference), run
    once and kept in `path`."""
    if path.exists():
        return json.loads(path.read_text())
    base = {k: v for k, v in spec["base"].items() if k != "membrane"}
    base["membrane"] = {k: v for k, v in spec["base"].get("membrane", {}).items()
                        if not k.startswith("network")}
    result = config.run(spec["experiment"], base, out=None, progress=False)
    write_json(path, result)
    return json.loads(path.read_text())


def _step(result: dict, force_pn: float) -> dict:
    return min(result["steps"], key=lambda s: abs(s["force_N"] * 1e12 - force_pn))


def tweezers_summary(ds, reference: dict) -> dict:
    """Per CV: the diameters (m) of every seed at every load step, their mean and SD at
    :data:`FORCES_PN`, and the regular network's."""
    out = {"force_N": ds["force_N"].values.tolist(), "regular": {
        "force_N": [s["force_N"] for s in reference["steps"]],
        **{k: [s[k] for s in reference["steps"]] for k in ("axial_m", "transverse_m")}},
        "at": {f"{f:g}": {k: _step(reference, f)[k] for k in ("axial_m", "transverse_m")}
               for f in FORCES_PN}, "cv": {}}
    for cv in ds[CV].values:
        row = {"failed": int((ds["status"].sel({CV: cv}) != "ok").sum())}
        for key in ("axial_m", "transverse_m", "polar_m"):
            values = ds[key].sel({CV: cv}).transpose(SEED, "force_N").values
            row[key] = values.tolist()
            for f in FORCES_PN:
                at = values[:, int(np.argmin(np.abs(ds["force_N"].values * 1e12 - f)))]
                row[f"{key}@{f:g}"] = [float(np.nanmean(at)), float(np.nanstd(at, ddof=1))]
        out["cv"][f"{cv:g}"] = row
    return out


def eds_summary(ds, reference: dict) -> dict:
    """Per CV: every seed's value, the mean and the SD of :data:`EDS_ROWS`, and the regular
    network's."""
    out = {"regular": registry.outputs("electrodeform", reference, [k for k, _, _ in EDS_ROWS]),
           "cv": {}}
    for cv in ds[CV].values:
        row = {"failed": int((ds["status"].sel({CV: cv}) != "ok").sum())}
        for key, _, _ in EDS_ROWS:
            values = ds[key].sel({CV: cv}).values.ravel()
            row[key] = {"seeds": values.tolist(), "mean": float(np.nanmean(values)),
                        "sd": float(np.nanstd(values, ddof=1))}
        out["cv"][f"{cv:g}"] = row
    return out


def page(summary: dict, quick: bool) -> list[str]:
    """The results section: the commands, one table per experiment."""
    tw, eds = summary["network_tweezers"], summary["network_eds"]
    seeds = summary["seeds"]
    lines = ["## A random spectrin network", "",
             "Produced by `python -m benchmarks.mechanics.network_heterogeneity"
             + (" --quick" if quick else "") + "`: the shipped studies (`rbc-ngs study "
             "network_tweezers.toml`, `rbc-ngs study network_eds.toml`) over "
             f"`membrane.network_seed` ({seeds} seeds) at two `membrane.network_cv`, correlation "
             "length 2 µm, `coarse`, the full cell; the regular network under the same settings "
             "as the reference. Mean ± standard deviation over the seeds (µm):", "",
             "| network | " + " | ".join(f"axial {f:g} pN | transverse {f:g} pN"
                                        for f in FORCES_PN) + " |",
             "|---" * (1 + 2 * len(FORCES_PN)) + "|",
             "| regular | " + " | ".join(f"{tw['at'][f'{f:g}'][k] * 1e6:.3f}" for f in FORCES_PN
                                        for k in ("axial_m", "transverse_m")) + " |"]
    for cv, row in tw["cv"].items():
        cells = [f"{row[f'{k}@{f:g}'][0] * 1e6:.3f} ± {row[f'{k}@{f:g}'][1] * 1e6:.3f}"
                 for f in FORCES_PN for k in ("axial_m", "transverse_m")]
        lines.append(f"| random, CV {cv} | " + " | ".join(cells) + " |")
    lines += ["", "Electro-deformation at 34 kV/m (0.68 V over the 20 µm gap), 500 kHz, "
              "the coupled Newton solve:", "",
              "| network | " + " | ".join(label for _, label, _ in EDS_ROWS) + " |",
              "|---" * (1 + len(EDS_ROWS)) + "|",
              "| regular | " + " | ".join(f"{eds['regular'][k] * s:.4f}" for k, _, s in EDS_ROWS)
              + " |"]
    for cv, row in eds["cv"].items():
        cells = [f"{row[k]['mean'] * s:.4f} ± {row[k]['sd'] * s:.4f}" for k, _, s in EDS_ROWS]
        lines.append(f"| random, CV {cv} | " + " | ".join(cells) + " |")
    failed = {f"{name} CV {cv}": row["failed"] for name in STUDIES
              for cv, row in summary[name]["cv"].items() if row["failed"]}
    lines += ["", "Failed points: " + (", ".join(f"{k}: {v}" for k, v in failed.items())
                                       if failed else "none") + f"; wall time "
              f"{summary['wall_time_s']:.0f} s of the points run by this call on a machine "
              f"with {os.cpu_count()} cores shared with other jobs.", ""]
    return lines


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_options(parser, "2 seeds at CV 0.3, the tweezers in 2 load steps")
    args = parser.parse_args(argv)
    outputs = Outputs(__file__, args.out)
    runs = outputs.data("network_heterogeneity_runs" + ("_quick" if args.quick else ""))
    summary, wall = {}, 0.0
    for name in STUDIES:
        s = spec(name, args.quick)
        ds = study.run(s, out=runs / name, workers=1, progress=True)
        wall += ds.attrs["points_s"]
        reference = regular(s, runs / f"{name}_regular.json")
        summary[name] = (tweezers_summary if s["experiment"] == "tweezers" else eds_summary)(
            ds, reference)
        summary["seeds"] = len(s["grid"]["membrane"]["network_seed"])
    summary["wall_time_s"] = wall
    write_json(outputs.data("network_heterogeneity" + ("_quick" if args.quick else "")
                            + ".json"), summary)
    lines = page(summary, args.quick)
    print("\n".join(lines))
    write_results_section(outputs.page("membrane_laws"), lines)


if __name__ == "__main__":
    main()
