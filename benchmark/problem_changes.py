"""Old path of :mod:`benchmark.analysis.problem_changes`, kept so that plugins and scripts importing it here work.

The name is the same module object (so a patched attribute is seen by the harness too).
"""

import sys

from .analysis import problem_changes

sys.modules[__name__] = problem_changes
