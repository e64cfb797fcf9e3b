"""``python -m pidm_bench.cli``: the ``pidm-bench`` command line."""

import sys

from pidm_bench.cli import main

sys.exit(main())
