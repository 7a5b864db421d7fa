"""``python -m fuzzytune``."""

import sys

from fuzzytune.cli.main import main

sys.exit(main())
