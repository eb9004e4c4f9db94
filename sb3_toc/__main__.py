"""``python -m sb3_toc``: the ``sb3-toc`` command line (see :mod:`sb3_toc.lab.cli`)."""

import sys

from sb3_toc.lab.cli import main

sys.exit(main())
