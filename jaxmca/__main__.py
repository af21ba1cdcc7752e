"""``python -m jaxmca``: the list of tools (``jaxmca.tools``)."""

import sys

from jaxmca.tools import listing

if __name__ == "__main__":
    print(listing())
    sys.exit(0)
