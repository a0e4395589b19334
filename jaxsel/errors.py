"""One error type for every problem a user can fix, the CLI wrapper that prints it, and the
CLIs' help formatter."""

from __future__ import annotations

import argparse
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


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends an option's default to its help unless the help already states one or there is
    none to state (``None``, a flag's ``False``)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or any(action.default is x for x in (None, False, argparse.SUPPRESS)):
            return text
        return super()._get_help_string(action)
