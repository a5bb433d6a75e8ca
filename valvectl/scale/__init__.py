"""Scale-out and resilience: executors (local threads/processes, Dask), checkpoints,
batch video analysis.

Everything here works on *independent pieces* (``Chunk`` s of an ensemble, blocks of a
spike scan, single video files) and never changes what a piece computes, so results are
bit-identical for any split, executor or number of workers. Dask is optional
(``pip install valvectl[dask]``); it is imported only when a scheduler is requested.
"""

from valvectl.scale.checkpoint import ChunkCheckpoint, checkpointed, config_key
from valvectl.scale.executors import (
    local_executor,
    open_executor,
    process_executor,
    resolve_scheduler,
)

__all__ = [
    "ChunkCheckpoint",
    "checkpointed",
    "config_key",
    "local_executor",
    "open_executor",
    "process_executor",
    "resolve_scheduler",
]
