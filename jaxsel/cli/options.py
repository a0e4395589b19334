"""The typed configs' flags (``jaxsel.options``): added to a parser from the fields, read back
over the config file's sections, and a refusal renamed to the flag or the file's key that set
the value."""

from __future__ import annotations

import argparse
import json

from jaxsel.errors import JaxselError
from jaxsel.options import shown
from jaxsel.run.options import Option, options_of


def _auto_or_int(text: str):
    """``auto``, or an integer (argparse's usage error names the flag otherwise)."""
    return text if text == "auto" else int(text)


def _flag_type(o: Option):
    if o.choices is not None:
        return str
    if o.default == "auto" and o.least is not None:
        return _auto_or_int
    if isinstance(o.default, bool):
        raise TypeError(f"{o.name}: a true/false option has no flag type")
    if isinstance(o.default, int) or o.least is not None:
        return int
    if isinstance(o.default, float):
        return float
    return str  # lists, files, JSON: parsed by ``value_of``


def help_of(o: Option) -> str:
    """The flag's help: the field's, with its default where it has one to show."""
    if o.shown_default is not None:
        default = o.shown_default
    elif o.default is None or o.default in ((), {}):
        default = None
    else:
        default = shown(o.default)
    return o.help + (f" (default: {default})" if default is not None else "")


def add_flags(group, section: str, skip: tuple = ()) -> None:
    """Add every flag of ``section``'s options (but ``skip``) to ``group``; each sets the
    field's own name and defaults to None (unset: the config file's value, else the field's)."""
    for o in options_of(section):
        if o.flag is None or o.name in skip:
            continue
        kind = _flag_type(o)
        metavar = o.metavar or {int: "N", float: "X"}.get(kind) if o.choices is None else None
        group.add_argument(
            o.flag,
            dest=o.name,
            type=kind,
            choices=o.choices,
            metavar=metavar,
            default=None,
            help=help_of(o).replace("%", "%%"),
        )


def given(args: argparse.Namespace, section: str, skip: tuple = ()) -> dict:
    """``section``'s fields that flags set, each as its field holds it."""
    out = {}
    for o in options_of(section):
        if o.flag is None or o.name in skip or getattr(args, o.name, None) is None:
            continue
        out[o.name] = value_of(o, getattr(args, o.name))
    return out


def value_of(o: Option, text):
    """A flag's value as its field takes it: a comma list, a JSON object, or itself."""
    if isinstance(o.default, tuple) and isinstance(text, str):
        items = [t.strip() for t in text.split(",") if t.strip()]
        if not items:
            raise JaxselError(f"{o.flag} needs at least one value", o.name)
        if all(isinstance(d, int) for d in o.default) and o.default:
            try:
                return tuple(int(t) for t in items)
            except ValueError:
                raise JaxselError(
                    f"{o.flag} must be comma-separated integers, got '{text}'"
                ) from None
        return tuple(items)
    if isinstance(o.default, dict):
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:
            raise JaxselError(
                f"{o.flag} is not valid JSON ({exc.msg} at column {exc.colno})"
            ) from None
        if not isinstance(value, dict):
            raise JaxselError(f"{o.flag} must be a JSON object of parameters, got {text!r}")
        return value
    return text


def built(section: str, make, kw: dict, flagged: set):
    """``make(kw)``, a refusal that names a field renamed to the flag where one set it, else
    to the config file's ``section`` and key."""
    try:
        return make(kw)
    except JaxselError as exc:
        if exc.param is None:
            raise
        flags = {o.name: o.flag for o in options_of(section) if o.flag}
        if exc.param in flagged and exc.param in flags:
            raise exc.renamed(flags) from None
        if exc.param in kw:
            raise exc.renamed({exc.param: f"{section} {exc.param}"}) from None
        raise
