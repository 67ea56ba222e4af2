"""Old path of :mod:`benchmark.checks.testing`, kept so that plugins and scripts importing it here keep working.

The name is the same module object (so a patched attribute is seen by the harness too).
"""

import sys

from .checks import testing

sys.modules[__name__] = testing
