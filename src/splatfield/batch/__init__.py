"""Collections of scenes: one operation over many scene files, in a process pool or on Ray, resumable.

See :func:`run_batch` (the library twin of ``splatfield batch``), :mod:`.plan` for how outputs are named,
:mod:`.manifest` for the record of what ran and :mod:`.engines` for the engines.
"""

from .engines import ENGINES, execute, run_tasks
from .manifest import MANIFEST_NAME, Record, read_manifest
from .plan import Task, expand_inputs, plan, stem_of
from .run import BatchResult, pending_tasks, run_batch

__all__ = ["ENGINES", "MANIFEST_NAME", "BatchResult", "Record", "Task", "execute", "expand_inputs", "pending_tasks",
           "plan", "read_manifest", "run_batch", "run_tasks", "stem_of"]
