"""One error type for every problem a user can fix and one warning type for what a run works
around. A library error names the Python parameter it is about (``param``); a command-line
entry point renames it to the flag that set it (``JaxselError.renamed``)."""

from __future__ import annotations

import errno
import re

MAX_LISTED = 8  # items a message lists before "… and N more", so that it stays one short line


def listed(items, most: int = MAX_LISTED) -> str:
    """``items`` joined by commas, the first ``most`` of them and then how many more."""
    items = [str(x) for x in items]
    text = ", ".join(items[:most])
    return text + (f", … and {len(items) - most} more" if len(items) > most else "")


class JaxselError(ValueError):
    """A problem with the user's input or files; its message is one line naming the problem.
    ``param``: the parameter the message opens with, where it is about one."""

    def __init__(self, message: str, param: str | None = None, *, mentions: tuple = ()):
        super().__init__(message)
        self.param = param
        self.mentions = tuple(mentions)  # other parameters the message names, as whole words

    def renamed(self, names: dict) -> JaxselError:
        """This error with its parameters called as the caller knows them (``names``:
        parameter → a flag, an estimator's parameter): the one it opens with and those it
        ``mentions``; itself where ``names`` holds none of them."""
        message = str(self)
        new = names.get(self.param) if self.param else None
        if new is not None and message.startswith(self.param):
            message = new + message[len(self.param) :]
        for name in self.mentions:
            if name in names:
                message = re.sub(rf"(?<![\w-]){re.escape(name)}(?![\w-])", names[name], message)
        if message == str(self):
            return self
        return JaxselError(message, new or self.param)


class StorageError(JaxselError):
    """A file the run must write could not be (a full disk): not the input's fault, so a
    command exits with 1, not 2."""

    exit_code = 1


def no_space(exc: BaseException) -> bool:
    """Whether ``exc``, or an exception it was raised from, is a full disk (ENOSPC)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
            return True
        exc = exc.__cause__ or exc.__context__
    return False


class JaxselWarning(UserWarning):
    """Something in the input a run worked around (a constant column left out); one line."""
