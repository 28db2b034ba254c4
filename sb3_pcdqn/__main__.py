"""``python -m sb3_pcdqn VERB ...``: the ``sb3-pcdqn`` command line."""

import sys

from sb3_pcdqn.cli import main

if __name__ == "__main__":
    sys.exit(main())
