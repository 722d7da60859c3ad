"""The `wormti` command line: a thin click skin over the library (installed as `wormti_cli`)."""

import os
import signal
import sys


def _interrupted_at_start(signum, frame) -> None:
    # Ctrl-C while Python is still importing (click, numpy, ...): nothing has started, so leave at once,
    # in one line rather than an import traceback. Each command installs its own handler once it runs.
    sys.stderr.write("interrupted\n")
    os._exit(130)


# only in the console script: a program that imports this package keeps its own Ctrl-C handling
if os.path.basename(sys.argv[0] if sys.argv else "") == "wormti":
    signal.signal(signal.SIGINT, _interrupted_at_start)
