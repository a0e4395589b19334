"""One error type for every problem a user can fix, and the CLI wrapper that prints it."""

from __future__ import annotations

import functools
import sys


class JaxselError(ValueError):
    """A problem with the user's input or files; its message is one line naming the problem."""


def cli_main(main):
    """Run a CLI ``main(argv)``: JaxselError -> one line on stderr and exit code 2."""

    @functools.wraps(main)
    def wrapper(argv=None):
        try:
            return main(argv)
        except JaxselError as exc:
            msg = " ".join(str(exc).split())
            print(f"error: {msg}", file=sys.stderr)
            raise SystemExit(2) from None

    return wrapper
