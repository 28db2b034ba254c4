"""``python tests/slow_writes.py ARGS``: the ``sb3-pcdqn`` CLI with every ``os.replace`` delayed by 0.3 s.

Every file of a run or a report is written to a temporary file and renamed into place; the delay keeps
each temporary file on disk long enough for a test to SIGKILL the process in the middle of that write.
"""

import os
import sys
import time

_replace = os.replace


def _slow_replace(src, dst, *args, **kwargs):  # type: ignore[no-untyped-def]
    time.sleep(0.3)
    return _replace(src, dst, *args, **kwargs)


os.replace = _slow_replace

if __name__ == "__main__":
    from sb3_pcdqn.cli import main

    sys.exit(main(sys.argv[1:]))
