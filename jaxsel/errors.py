"""One error type for every problem a user can fix and one warning type for what a run works
around. A library error names the Python parameter it is about (``param``); a command-line
entry point renames it to the flag that set it (``JaxselError.renamed``)."""

from __future__ import annotations


class JaxselError(ValueError):
    """A problem with the user's input or files; its message is one line naming the problem.
    ``param``: the parameter the message opens with, where it is about one."""

    def __init__(self, message: str, param: str | None = None):
        super().__init__(message)
        self.param = param

    def renamed(self, names: dict) -> JaxselError:
        """This error with its parameter called as the caller knows it (``names``: parameter →
        a flag, an estimator's parameter); itself where ``names`` does not hold it."""
        new = names.get(self.param) if self.param else None
        message = str(self)
        if new is None or not message.startswith(self.param):
            return self
        return JaxselError(new + message[len(self.param) :], new)


class JaxselWarning(UserWarning):
    """Something in the input a run worked around (a constant column left out); one line."""
