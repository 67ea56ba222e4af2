"""Old path of :mod:`benchmark.run.executor`, kept so that plugins and scripts importing it here keep working.

The name is the same module object (so a patched attribute is seen by the harness too).
"""

import sys

from .run import executor

sys.modules[__name__] = executor
