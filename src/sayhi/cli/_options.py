"""Options declared once: command-line options made from option dataclasses' fields.

A field made with :func:`sayhi._option.option` is an option of every command
built from its dataclass (``@with_options(LaunchOptions, ...)``): its name,
default and help are the field's, and the command gets back one
:class:`Parsed` from which it builds its options objects
(``args.build(LaunchOptions, station=...)``). A command's own options (those
that belong to no library dataclass) are fields of a small dataclass beside
the command, declared the same way. Adding an option is adding a field.
"""

from __future__ import annotations

import dataclasses
import inspect
import sys
import typing
from collections.abc import Callable
from typing import Any

import typer

from sayhi._option import CLI

__all__ = ["OptionField", "Parsed", "help_of", "option_fields", "with_options"]


@dataclasses.dataclass(frozen=True)
class OptionField:
    """One option of a command: the field it comes from and how it is spelled."""

    owner: type
    field: dataclasses.Field
    spec: dict
    param: str  # the Python name of the parameter (unique in the command)
    flags: tuple[str, ...]
    annotation: Any

    @property
    def name(self) -> str:
        return self.field.name

    def field_default(self):
        f = self.field
        if f.default is not dataclasses.MISSING:
            return f.default
        if f.default_factory is not dataclasses.MISSING:
            return f.default_factory()
        return ...

    def to_field(self, value):
        """The field's value for the option's parsed ``value``."""
        if self.spec.get("many"):
            return tuple(value) if value else self.field_default()
        scale = self.spec.get("scale", 1)
        return value * scale if scale != 1 and value is not None else value

    def typer_option(self, env_prefix: str | None):
        spec, default = self.spec, self.field_default()
        if spec.get("many"):
            default = None
        elif spec.get("scale", 1) != 1 and default not in (None, ...):
            default = default // spec["scale"]
        env = spec.get("envvar")
        if env is None and env_prefix is not None:
            env = env_prefix + self.flags[0].split("/")[0].lstrip("-").upper().replace("-", "_")
        extra = {k: spec[k] for k in ("min", "max", "show_default") if k in spec}
        return typer.Option(default, *self.flags, help=self.help(), envvar=env, **extra)

    def help(self) -> str:
        """The help text (a callable one is called: a registry's kinds, read when asked)."""
        text = self.spec.get("help", "")
        return text() if callable(text) else text


def _annotation(cls: type, f: dataclasses.Field, spec: dict):
    if "cli_type" in spec:
        kind = spec["cli_type"]
    else:
        kind = f.type
        if isinstance(kind, str):
            kind = eval(kind, vars(sys.modules[cls.__module__]))  # noqa: S307  (the class's own)
    if spec.get("many"):  # tuple[T, ...], or None of it, or a single T: a list of T
        args = [a for a in typing.get_args(kind) if a is not type(None)] or [kind]
        if typing.get_origin(args[0]) is tuple:
            args = [a for a in typing.get_args(args[0]) if a is not Ellipsis]
        return list[args[0]]
    return kind


def _flags(f: dataclasses.Field, spec: dict, kind) -> tuple[str, ...]:
    flag = spec.get("flag")
    if flag is None:
        dashed = "--" + f.name.replace("_", "-")
        flag = f"{dashed}/--no-{dashed[2:]}" if kind is bool else dashed
    return (flag,) if isinstance(flag, str) else tuple(flag)


def option_fields(*classes: type) -> list[OptionField]:
    """The option fields of ``classes``, in order; a flag twice is an error (said at import)."""
    out, seen = [], {}
    for cls in classes:
        for f in dataclasses.fields(cls):
            spec = f.metadata.get(CLI)
            if spec is None:
                continue
            kind = _annotation(cls, f, spec)
            opt = OptionField(cls, f, spec, f"{cls.__name__}__{f.name}", _flags(f, spec, kind),
                              kind)  # fmt: skip
            for flag in (s for d in opt.flags for s in d.split("/")):
                if flag in seen:
                    raise TypeError(f"option {flag} of {cls.__name__}.{f.name} is also "
                                    f"{seen[flag]}'s")  # fmt: skip
                seen[flag] = f"{cls.__name__}.{f.name}"
            out.append(opt)
    return out


class Parsed:
    """A command's parsed options, by field, and the options objects built from them."""

    def __init__(self, options: list[OptionField], values: dict[str, Any]):
        self._values = {(o.owner, o.name): o.to_field(values[o.param]) for o in options}

    def of(self, cls: type) -> dict[str, Any]:
        """``field name -> value`` of ``cls``'s options."""
        return {name: v for (owner, name), v in self._values.items() if owner is cls}

    def get(self, cls: type, name: str):
        return self._values[(cls, name)]

    def build(self, cls: type, base=None, **overrides):
        """``cls`` from its options (fields without one keep their defaults, or ``base``'s)."""
        values = self.of(cls) | overrides
        return dataclasses.replace(base, **values) if base is not None else cls(**values)


def with_options(*classes: type, env_prefix: str | None = None) -> Callable:
    """Give a command the options of ``classes``; it is called with ``args`` (a :class:`Parsed`).

    The command's own parameters (arguments, say) come first, as declared;
    ``env_prefix`` (``"SAYHI_"``) reads every option not given from
    ``SAYHI_<FLAG>`` unless its field names another variable. The wrapper
    keeps the fields in ``wrapper.option_fields`` (tests check each option
    has one).
    """
    options = option_fields(*classes)

    def decorate(command: Callable) -> Callable:
        own = [p for p in inspect.signature(command, eval_str=True).parameters.values()
               if p.name != "args"]  # fmt: skip
        params = own + [inspect.Parameter(o.param, inspect.Parameter.KEYWORD_ONLY,
                                          default=o.typer_option(env_prefix),
                                          annotation=o.annotation) for o in options]  # fmt: skip
        names = {o.param for o in options}

        def wrapper(**kwargs):
            values = {k: kwargs.pop(k) for k in list(kwargs) if k in names}
            return command(Parsed(options, values), **kwargs)

        wrapper.__signature__ = inspect.Signature(params)
        wrapper.__name__, wrapper.__doc__ = command.__name__, command.__doc__
        wrapper.__module__, wrapper.__qualname__ = command.__module__, command.__qualname__
        wrapper.option_fields = options
        return wrapper

    return decorate


def help_of(cls: type, name: str) -> str:
    """The help of option field ``cls.name`` (for another command's option of the same thing)."""
    return next(o.help() for o in option_fields(cls) if o.name == name)
