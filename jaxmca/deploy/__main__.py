"""``python -m jaxmca.deploy``: see ``jaxmca.deploy.cli``."""

import sys

from jaxmca.deploy.cli import main

sys.exit(main())
