"""``python -m jaxpd.cli``: the same as the ``jaxpd`` command."""

import sys

from . import main

sys.exit(main())
