"""Experiments of the paper, one module per `rbc-ngs` sub-command: `ellipsoid` (§5.1), `tweezers`
(§5.2), `electrodeform` (§5.3).

Each provides a validated ``Settings`` dataclass, ``simulate(settings, *, stops=None,
on_step=None, out=None, progress=False, ...) -> Result`` (``Result.to_dict()`` is the ``--json``
output, ``Result.outputs()`` the registered outputs), ``add_arguments(parser)`` and
``summary(result) -> str``, and is registered in :mod:`rbc_ngs.registry`; :mod:`rbc_ngs.config`
builds the Settings from a configuration. `tweezers` and `electrodeform` are packages (settings,
run loop, files, command); the coupled problem of one potential step that `electrodeform` drives
is :mod:`rbc_ngs.coupling.problem`. The modules ``electrodeform_step``, ``electrodeform_files``,
``electrodeform_time`` and ``tweezers_files`` keep the earlier import paths.
"""
