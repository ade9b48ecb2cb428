"""The checkpoints and output files of the electro-deformation run now live in
:mod:`rbc_ngs.experiments.electrodeform.files`; this module keeps the earlier import path.

A patch of a name here does not reach the run: patch it in
:mod:`rbc_ngs.experiments.electrodeform.files`.
"""
from .electrodeform.files import (CHECKPOINT, CSV_COLUMNS, ELECTRIC, ELECTRIC_FILES, OUTPUT_FILES,
                                  SOLVER_CONTROLS, STATE_KEYS, STEP_KEYS, TIME_CHECKPOINT,
                                  TIME_COLUMNS, TIME_STATE_KEYS, TIME_STATES, Checkpoint,
                                  checkpoint_inputs, prepare_folder, read_checkpoint,
                                  read_time_checkpoint, restore, write_checkpoint, write_outputs,
                                  write_time_checkpoint, write_vtk)

__all__ = [
    "CHECKPOINT", "CSV_COLUMNS", "ELECTRIC", "ELECTRIC_FILES", "OUTPUT_FILES", "SOLVER_CONTROLS",
    "STATE_KEYS", "STEP_KEYS", "TIME_CHECKPOINT", "TIME_COLUMNS", "TIME_STATE_KEYS",
    "TIME_STATES", "Checkpoint", "checkpoint_inputs", "prepare_folder", "read_checkpoint",
    "read_time_checkpoint", "restore", "write_checkpoint", "write_outputs",
    "write_time_checkpoint", "write_vtk",
]
