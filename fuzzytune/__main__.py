"""``python -m fuzzytune``: Ctrl-C even while the command line is being imported exits 130."""

import sys

try:
    from fuzzytune.cli.main import entry
except KeyboardInterrupt:  # pragma: no cover - timing-dependent
    sys.exit(130)

entry()
