"""Old path of :mod:`benchmark.planning.suite`, kept so that plugins and scripts importing it here keep working.

The name is the same module object (so a patched attribute is seen by the harness too).
"""

import sys

from .planning import suite

sys.modules[__name__] = suite
