"""``python -m jaxmca.data``: the reference-data CLI under its first name (``jaxmca.reference.cli``)."""

import sys

from jaxmca.reference.cli import main

if __name__ == "__main__":
    sys.exit(main())
