"""``python -m invpend`` and the ``invpend`` console script: the command line, with Ctrl-C answered in one line.

The command line itself is :func:`invpend.cli.main`. This wrapper also
covers what happens outside it: a Ctrl-C while the modules load (exit 130,
one line, no traceback), and one while Python shuts down after the command
has finished (ignored: the work is done and written).
"""

import signal
import sys


def main() -> int:
    try:
        from invpend.cli import main as command_line

        code = command_line()
    except KeyboardInterrupt:
        print("invpend: interrupted", file=sys.stderr)
        code = 130
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


if __name__ == "__main__":
    sys.exit(main())
