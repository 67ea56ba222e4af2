"""Old path of the command line, :mod:`miocp_bench.cli` (``benchmark.cli.main`` and
``python -m benchmark.cli`` keep working); the same module object, so a patched attribute is
seen by the command too.
"""

import sys

from miocp_bench import cli

if __name__ == "__main__":
    sys.exit(cli.main())
sys.modules[__name__] = cli
