"""``python -m services.regress [DIR ...] [flags]``: the same as ``millsim regress``."""

import sys

from services.cli import main

if __name__ == "__main__":
    main(["regress", *sys.argv[1:]])
