"""``python -m jaxmca.evaluate``: J of a policy file per validation drive (``jaxmca.validation.evaluate``)."""

import sys

from jaxmca.validation.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
