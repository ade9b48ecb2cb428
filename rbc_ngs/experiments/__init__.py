"""Experiments of the paper, one module per `rbc-ngs` sub-command: `ellipsoid` (§5.1), `tweezers`
(§5.2), `electrodeform` (§5.3).

Each provides a validated ``Settings`` dataclass, ``simulate(settings, out=None, *,
progress=False, ...) -> Result`` (``Result.to_dict()`` is the ``--json`` output),
``add_arguments(parser)`` and ``summary(result) -> str``; :mod:`rbc_ngs.config` builds the
Settings from a configuration.
"""
