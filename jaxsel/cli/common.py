"""What every command shares: the wrapper that prints a ``JaxselError`` or a
``JaxselWarning`` as one line (exit code 2 for an error), naming the flag instead of the
library's parameter, the help formatter and the parser whose usage errors are one line."""

from __future__ import annotations

import argparse
import functools
import sys
import warnings

from jaxsel.errors import JaxselError, JaxselWarning, no_space


def _one_line(message, category, filename, lineno, line=None):
    if issubclass(category, JaxselWarning):
        return f"warning: {message}\n"
    return _default_format(message, category, filename, lineno, line)


_default_format = warnings.formatwarning


# Library parameters that every command taking them sets by the same flag.
COMMON_FLAGS = {
    "seed": "--seed",
    "task": "--task",
    "sample_rate_hz": "--sample-rate",
    "split": "--split",
    "groups": "--group",
    "test_size": "--test-size",
}


def cli_main(main=None, *, flags: dict | None = None):
    """Run a CLI ``main(argv)``: JaxselError -> one line on stderr and exit code 2, its
    parameter renamed by ``flags`` (parameter → flag); a JaxselWarning -> one line on stderr.
    Usable bare (``@cli_main``) or with flags (``@cli_main(flags={...})``)."""
    if main is None:
        return functools.partial(cli_main, flags=flags)

    @functools.wraps(main)
    def wrapper(argv=None):
        warnings.formatwarning = _one_line
        try:
            return main(argv)
        except JaxselError as exc:
            msg = " ".join(str(exc.renamed(COMMON_FLAGS | (flags or {}))).split())
            print(f"error: {msg}", file=sys.stderr)
            raise SystemExit(getattr(exc, "exit_code", 2)) from None
        except OSError as exc:
            if not no_space(exc):
                raise
            where = f" writing {exc.filename}" if exc.filename else ""
            print(f"error: no space left on the device{where}", file=sys.stderr)
            raise SystemExit(1) from None

    return wrapper


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Appends an option's default to its help unless the help already states one or there is
    none to state (``None``, a flag's ``False``); the description and the examples after the
    options keep their lines."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or any(action.default is x for x in (None, False, argparse.SUPPRESS)):
            return text
        return super()._get_help_string(action)


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with a usage error as one line, ``prog: error: …; see --help``, and
    exit code 2 (argparse prints the whole usage first, 13–27 lines before the one that
    says what is wrong)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}; see --help\n")
