"""The ``partflow`` command's first code: it takes Ctrl-C and SIGTERM before anything heavy is
imported (the CLI's modules took up to 0.2 s to import on a loaded machine, and a signal in
that window printed a traceback or, for SIGTERM, ended the process without a word), then
hands over to :func:`partflow.cli.main`, which takes both over for the run."""

import signal
import sys


class _Terminated(BaseException):
    """SIGTERM while the CLI is being imported."""


def _terminate(signum, frame):
    raise _Terminated()


def main() -> int:
    try:
        signal.signal(signal.SIGTERM, _terminate)
    except ValueError:  # (not the main thread: leave signals alone)
        pass
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:
        print("error: interrupted while starting (nothing was written)", file=sys.stderr)
        return 130
    except _Terminated:
        print("error: terminated while starting (nothing was written)", file=sys.stderr)
        return 143
    return cli_main()
