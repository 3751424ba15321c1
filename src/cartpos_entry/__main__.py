"""``python -m cartpos_entry``: the ``cartpos`` command (see :mod:`cartpos_entry`)."""

import sys

from cartpos_entry import main

sys.exit(main())
