"""``python -m jaxmca.reference``: see ``jaxmca.reference.cli``."""

import sys

from jaxmca.reference.cli import main

sys.exit(main())
