"""``python -m validation``: the ``halfcar-mj`` command line (:mod:`validation.cli`)."""

import sys

from validation.cli import main

sys.exit(main())
