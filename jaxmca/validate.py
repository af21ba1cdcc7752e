"""``python -m jaxmca.validate``: MCAs compared on drives (``jaxmca.validation.validate``)."""

import sys

from jaxmca.validation.validate import main

if __name__ == "__main__":
    sys.exit(main())
