"""One error type for every problem a user can fix, one warning type for what a run works
around, the CLI wrapper that prints them one line each, and the CLIs' help formatter."""

from __future__ import annotations

import argparse
import functools
import sys
import warnings


class JaxselError(ValueError):
    """A problem with the user's input or files; its message is one line naming the problem."""


class JaxselWarning(UserWarning):
    """Something in the input a run worked around (a constant column left out); one line."""


def _one_line(message, category, filename, lineno, line=None):
    if issubclass(category, JaxselWarning):
        return f"warning: {message}\n"
    return _default_format(message, category, filename, lineno, line)


_default_format = warnings.formatwarning


def cli_main(main):
    """Run a CLI ``main(argv)``: JaxselError -> one line on stderr and exit code 2; a
    JaxselWarning -> one line on stderr."""

    @functools.wraps(main)
    def wrapper(argv=None):
        warnings.formatwarning = _one_line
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
