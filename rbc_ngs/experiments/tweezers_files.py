"""The tweezers run's files (outputs and checkpoints) now live in
:mod:`rbc_ngs.experiments.tweezers.files`; this module keeps the earlier import path
(``from rbc_ngs.experiments import tweezers_files``) working."""
from .tweezers.files import (CHECKPOINT, FILES, STATES, Checkpoint, checkpoint_inputs, prepare,
                             read_checkpoint, write_inputs)

__all__ = ["CHECKPOINT", "FILES", "STATES", "Checkpoint", "checkpoint_inputs", "prepare",
           "read_checkpoint", "write_inputs"]
