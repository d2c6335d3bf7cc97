"""Imported by the process pool's forkserver, and by nothing else: the forkserver dies with the
driver that started it.

The pool's workers are children of the forkserver, not of the driver, and the forkserver itself
would outlive a driver killed with ``kill -9`` as long as a worker lives (each holds its "alive"
pipe open). Importing this module, which the forkserver does first (``set_forkserver_preload``
in ``pool.py``), asks Linux to SIGKILL the importing process when its parent, the driver, dies
(``PR_SET_PDEATHSIG``); each worker asks the same about the forkserver (``pool._die_with_parent``),
so a dead driver takes the whole tree with it, planners busy in compiled code included. On other
systems importing it does nothing and the workers watch the driver themselves.
"""

from __future__ import annotations

from gridbench.execution.pool import die_with_parent

die_with_parent()
