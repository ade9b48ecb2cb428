"""A folder of finished forward runs (``rbc-ngs fit --cache DIR``), so that a fit stopped by an
interrupt or a crash and run again with the same folder replays the runs it had made (the
optimiser is deterministic) instead of repeating them.

Each run is one file ``<identity>.json``, the identity that of its ``Settings`` and stops
(:func:`rbc_ngs.canonical.identity`), holding the package version, the settings, the stops and
what the fit reads of the run's result. A run of another package version is not used.

Folders written before the forwards took ``Settings`` name their files by the identity of the
study's point hash of a configuration and hold that configuration (``"config"``) instead of the
settings: they are read too (:meth:`RunCache._legacy`), each record found under the identity of
the settings its configuration makes, and left as they are.
"""
from __future__ import annotations

import json
from pathlib import Path

from .. import __version__
from .. import config as configuration
from ..canonical import identity, plain


class RunCache:
    """The finished runs of `experiment` kept in `folder` (created on the first write)."""

    def __init__(self, folder, experiment: str):
        self.folder = Path(folder)
        self.experiment = experiment
        self._legacy_paths = None   # identity -> file of a record in the earlier format

    @staticmethod
    def key(settings, stops) -> str:
        """A run's identity: that of its settings and stops."""
        return identity(settings, [float(v) for v in stops])

    def get(self, settings, stops) -> dict | None:
        """The kept result of the run (`settings`, `stops`), or None (not there, unreadable or
        of another package version)."""
        key = self.key(settings, stops)
        record = _read(self.folder / f"{key}.json")
        if record is None and key in self._legacy():
            record = _read(self._legacy()[key])
        return record["result"] if record is not None else None

    def put(self, settings, stops, result: dict) -> None:
        """Keep the `result` of the run (`settings`, `stops`)."""
        from ..io import write_json

        write_json(self.folder / f"{self.key(settings, stops)}.json", {
            "version": __version__, "settings": plain(settings), "stops": plain(stops),
            "result": result})

    def _legacy(self) -> dict:
        """identity -> file of every record of the earlier format in the folder (read once): the
        identity of the settings its configuration makes and of its stops."""
        if self._legacy_paths is None:
            self._legacy_paths = {}
            for path in sorted(self.folder.glob("*.json")):
                record = _read(path, any_version=True)
                if record is None or "config" not in record:
                    continue
                try:
                    settings = configuration.make_settings(self.experiment, record["config"])
                except ValueError:
                    continue
                self._legacy_paths[self.key(settings, record["stops"])] = path
        return self._legacy_paths


def _read(path: Path, any_version: bool = False) -> dict | None:
    """The record in `path`, or None (no such file, not JSON, or of another package version
    unless `any_version`)."""
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(record, dict) or not (any_version or record.get("version") == __version__):
        return None
    return record
