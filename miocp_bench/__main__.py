"""``python -m miocp_bench``: the ``miocp-bench`` command."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
