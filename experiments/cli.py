"""Command-line helpers shared by the experiments' entry points.

Method specs (``--method`` of the RAIL job): comma-separated items; an item without ``=``
starts a method (``name`` or ``name:key=value``), an item ``key=value`` adds a constructor
parameter to the method before it::

    mc-elmap:stretch_gain=1,n_nodes=150,cartesian,mccb:n_components=3

A method is a name of :data:`mcelmap.baselines.ALL_METHODS` or a plug-in, any class with
``fit(demos)`` and ``reproduce(constraints)`` named ``package.module:ClassName`` (parameters
after a second colon: ``my_pkg.methods:MeanPath:n_nodes=50``).

Commas inside brackets or quotes do not split (``weighting=(1,0,0)``). Values are Python
literals (int, float, bool, None, strings, tuples) read by :func:`ast.literal_eval`; anything
else is kept as the raw string (``init=first``). Keys and values are checked against the class
:func:`mcelmap.baselines.make_method` builds (:func:`mcelmap.baselines.check_method_params`).
"""

from __future__ import annotations

import argparse
import ast
import json
import logging
import re
import sys
import warnings
from dataclasses import dataclass

from mcelmap.baselines import ALL_METHODS, check_method_params, is_plugin
from mcelmap.errors import ConfigurationError, ConvergenceWarning

log = logging.getLogger(__name__)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """``--help`` of every command: descriptions as written, and every option's default
    (appended unless the help text already says it; flags and unset options have none)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or default is None
            or default is False
            or default == argparse.SUPPRESS
            or not action.option_strings
        ):
            return text
        return f"{text} (default: %(default)s)" if text else "default: %(default)s"


def dispatch_parser(
    prog: str, description: str, commands: dict[str, str], dest: str, metavar: str
) -> argparse.ArgumentParser:
    """A parser that reads only the command's name (``commands``: name -> help), one of which
    is required; the rest of the line is the command's own (its ``--help`` included)."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    names = parser.add_subparsers(dest=dest, required=True, metavar=metavar)
    for name, text in commands.items():
        names.add_parser(name, help=text, add_help=False)
    return parser


def expect_truncated_em() -> None:
    """The jobs fit with the EM stopped at its ``max_iter`` (the paper's 10 iterations) on
    purpose and record whether it settled (``converged``/``n_iter`` in LASA's results, the
    ``EM iterations`` of the RAIL fit tables): the ConvergenceWarning each fit would raise is
    not repeated on the console (nor in forked workers, which inherit the filter)."""
    warnings.filterwarnings("ignore", category=ConvergenceWarning)


def parse_names(text: str, valid: tuple[str, ...], flag: str) -> tuple[str, ...]:
    """``"a,b"`` -> ("a", "b"), each one of ``valid``; else exit with a message naming ``flag``."""
    items = tuple(s.strip() for s in text.split(",") if s.strip())
    unknown = [s for s in items if s not in valid]
    if unknown or not items:
        raise SystemExit(
            f"error: {flag}: unknown or empty {unknown or text!r}; choose from {', '.join(valid)}"
        )
    return items


def fail(message: str, code: int = 2) -> SystemExit:
    """Print ``error: message`` (one line) to stderr; the SystemExit to raise (exit ``code``)."""
    print(f"error: {message}", file=sys.stderr)
    return SystemExit(code)


_PLAIN_STRING = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-/]*")


@dataclass(frozen=True)
class MethodSpec:
    """A method name and its constructor parameters, ``params`` sorted by key."""

    name: str
    params: tuple[tuple[str, object], ...] = ()

    @property
    def kwargs(self) -> dict:
        return dict(self.params)

    @property
    def spec(self) -> str:
        """The canonical spec: ``name`` or ``name:key=value,...`` with sorted keys; parsing it
        with :func:`parse_method_specs` gives this spec back."""
        if not self.params:
            return self.name
        return f"{self.name}:" + ",".join(f"{k}={format_value(v)}" for k, v in self.params)

    @property
    def params_json(self) -> str:
        """The parameters as a JSON object, sorted keys (tuples become lists)."""
        return json.dumps(self.kwargs, sort_keys=True, default=repr)

    def __str__(self) -> str:
        return self.spec


def parse_value(text: str) -> object:
    """A parameter value: a Python literal if ``text`` is one, else ``text`` itself."""
    text = text.strip()
    try:
        return ast.literal_eval(text)
    except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
        return text


def format_value(value: object) -> str:
    """``value`` as :func:`parse_value` reads it back: bare for a plain word, tuples and lists
    without spaces (``(1,0,0)``), else its repr."""
    if isinstance(value, str) and _PLAIN_STRING.fullmatch(value) and parse_value(value) == value:
        return value
    if isinstance(value, tuple | list):
        items = ",".join(repr(v) if isinstance(v, str) else format_value(v) for v in value)
        if isinstance(value, list):
            return f"[{items}]"
        return f"({items},)" if len(value) == 1 else f"({items})"
    return repr(value)


def split_top_level(text: str, flag: str) -> list[str]:
    """``text`` split at the commas outside brackets and quotes."""
    items, current, depth, quote = [], [], 0, ""
    for char in text:
        if quote:
            quote = "" if char == quote else quote
        elif char in "'\"":
            quote = char
        elif char in "([{":
            depth += 1
        elif char in ")]}":
            depth -= 1
            if depth < 0:
                raise fail(f"{flag}: unbalanced {char!r} in {text!r}")
        elif char == "," and depth == 0:
            items.append("".join(current))
            current = []
            continue
        current.append(char)
    if quote or depth:
        raise fail(f"{flag}: unclosed {'quote' if quote else 'bracket'} in {text!r}")
    items.append("".join(current))
    return [item.strip() for item in items]


def parse_method_specs(
    text: str, flag: str = "--method", valid: tuple[str, ...] = ALL_METHODS
) -> tuple[MethodSpec, ...]:
    """``--method`` text -> method specs (grammar in the module doc), each checked by building
    the method. ``all`` is every name of ``valid``. Any problem exits (code 2) with one line
    naming ``flag``, the method and the key at fault, and what is allowed."""
    if text.strip() == "all":
        return tuple(MethodSpec(name) for name in valid)
    methods: list[tuple[str, dict]] = []
    for item in split_top_level(text, flag):
        if not item:
            continue
        key, eq, value = item.partition("=")
        if not eq or ":" in key:  # a new method: "name" or "name:key=value"
            name, _, first = item.partition(":")
            name = name.strip()
            head, _, rest = first.partition(":")
            if name not in valid and is_plugin(f"{name}:{head.strip()}"):  # module:Class[:k=v]
                name, first = f"{name}:{head.strip()}", rest
            if name not in valid and not is_plugin(name):
                raise fail(f"{flag}: unknown method {name!r}; choose from all, {', '.join(valid)}"
                           ", or a plug-in package.module:ClassName")  # fmt: skip
            methods.append((name, {}))
            if not first.strip():
                continue
            key, eq, value = first.partition("=")
            if not eq:
                raise fail(f"{flag} {name}: {first!r} is not key=value")
        if not methods:
            raise fail(f"{flag}: {item!r} comes before any method name (use name:{item})")
        name, params = methods[-1]
        key = key.strip()
        if not key.isidentifier():
            raise fail(f"{flag} {name}: {key!r} is not a parameter name")
        if key in params:
            raise fail(f"{flag} {name}: {key} given twice")
        if not value.strip():
            raise fail(f"{flag} {name}: {key}= has no value")
        params[key] = parse_value(value)
    if not methods:
        raise fail(f"{flag}: unknown or empty {text!r}; choose from all, {', '.join(valid)}")
    specs = []
    for name, params in methods:
        try:
            check_method_params(name, params)
        except ConfigurationError as exc:
            raise fail(f"{flag} {exc}") from None
        specs.append(MethodSpec(name, tuple(sorted(params.items()))))
    unique = tuple({s.spec: s for s in specs}.values())  # in order of first mention
    if len(unique) < len(specs):
        seen = [s.spec for s in specs]
        twice = sorted({s for s in seen if seen.count(s) > 1})
        log.warning("%s: %s given more than once; each runs once", flag, ", ".join(twice))
    return unique
