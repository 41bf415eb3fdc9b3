"""``python -m adoc_cvx.cli ...`` runs the ``adoc-cvx`` command line (same exit codes)."""

import sys

from adoc_cvx.cli import main

sys.exit(main())
