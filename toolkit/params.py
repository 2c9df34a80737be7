"""Frozen, validated parameter objects that round-trip through plain dicts (JSON, TOML).

A parameter object is a frozen dataclass deriving from :class:`Params`. Numeric fields declare
their inclusive range with :func:`number`, string fields their allowed values with
:func:`choice`; one validator and one dict parser serve every such class, so a bad value or an
unknown key is reported the same way everywhere: by its dotted name (``view.azimuth``), the
value given, and what is allowed. Genotypes, scenes and recipes are all built this way.
"""

from __future__ import annotations

import json
import math
import sys
import types
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, ClassVar, TypeVar, Union, get_args, get_origin, get_type_hints

from toolkit.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

P = TypeVar("P", bound="Params")


class ParamError(InputError):
    """A parameter that is unknown, missing, of the wrong type, or out of range."""


def read_toml(path: str | Path, what: str, error: type[InputError] = InputError
              ) -> dict[str, Any]:
    """The table in a TOML file; a missing or malformed file raises ``error`` naming it."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} file not found: {path}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None


def number(default: Any, lo: float, hi: float, doc: str) -> Any:
    """A numeric field with its default, inclusive range ``[lo, hi]`` and one-line meaning."""
    return field(default=default, metadata={"range": (lo, hi), "doc": doc})


def choice(default: str, options: tuple[str, ...], doc: str) -> Any:
    """A string field that must be one of ``options``."""
    return field(default=default, metadata={"choices": options, "doc": doc})


@dataclass(frozen=True)
class Params:
    """Base of parameter objects: validation on construction, and dict conversion.

    Subclasses may set ``NOUN`` (how messages name a field: "gene", "setting") and ``ERROR``
    (the exception raised, a subclass of :class:`~toolkit.errors.InputError`).
    """

    NOUN: ClassVar[str] = "parameter"
    ERROR: ClassVar[type[InputError]] = ParamError
    FILE: ClassVar[str] = "parameter"  # what a TOML file of these is called in messages

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if "range" in f.metadata:
                lo, hi = f.metadata["range"]
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise self.ERROR(f"{self.NOUN} '{f.name}' = {value!r}; expected a number "
                                     f"in [{lo}, {hi}]")
                if not (math.isfinite(value) and lo <= value <= hi):
                    raise self.ERROR(f"{self.NOUN} '{f.name}' = {value!r} is out of range; "
                                     f"expected a value in [{lo}, {hi}] ({f.metadata['doc']})")
            if "choices" in f.metadata and value not in f.metadata["choices"]:
                raise self.ERROR(f"{self.NOUN} '{f.name}' = {value!r}; expected one of "
                                 f"{', '.join(f.metadata['choices'])}")

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON-ready nested dict of every field."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Params):
                out[f.name] = value.to_dict()
            elif isinstance(value, tuple):
                out[f.name] = [v.to_dict() if isinstance(v, Params) else v for v in value]
            else:
                out[f.name] = value
        return out

    @classmethod
    def from_toml(cls: type[P], path: str | Path) -> P:
        """Read from a TOML file; errors name the file and the setting."""
        data = read_toml(path, cls.FILE, cls.ERROR)
        try:
            return cls.from_dict(data)
        except InputError as exc:
            raise cls.ERROR(f"{path}: {exc}") from None

    @classmethod
    def from_dict(cls: type[P], data: Any, where: str = "") -> P:
        """Build from a nested dict; unknown keys and bad values raise ``cls.ERROR``."""
        if not isinstance(data, dict):
            raise cls.ERROR(f"section '{where or cls.__name__}' is {type(data).__name__}; "
                            f"expected a table of {cls.NOUN}s")
        hints = get_type_hints(cls)
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            name = f"{where}.{unknown[0]}" if where else unknown[0]
            raise cls.ERROR(f"unknown {cls.NOUN} '{name}'; expected one of: {', '.join(known)}")
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            path = f"{where}.{name}" if where else name
            kwargs[name] = _parse(cls, hints[name], value, path)
        for name, f in known.items():
            if name not in kwargs and f.default is MISSING and f.default_factory is MISSING:
                raise cls.ERROR(f"{cls.NOUN} '{where + '.' if where else ''}{name}' is missing")
        try:
            return cls(**kwargs)
        except cls.ERROR as exc:
            if where:
                prefix = f"{cls.NOUN} '"
                raise cls.ERROR(str(exc).replace(prefix, f"{prefix}{where}.", 1)) from None
            raise


def _parse(owner: type[Params], hint: Any, value: Any, path: str) -> Any:
    error, noun = owner.ERROR, owner.NOUN
    origin = get_origin(hint)
    if isinstance(hint, type) and is_dataclass(hint) and issubclass(hint, Params):
        return hint.from_dict(value, path)
    if origin is tuple:
        args = get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise error(f"{noun} '{path}' = {value!r}; expected a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_parse(owner, args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise error(f"{noun} '{path}' has {len(value)} entries; expected {len(args)}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_parse(owner, a, v, f"{path}[{i}]") for i, (a, v) in pairs)
    if origin in (Union, types.UnionType):
        raise TypeError(f"unsupported {noun} type {hint} at {path}")
    if hint is bool:
        if not isinstance(value, bool):
            raise error(f"{noun} '{path}' = {value!r}; expected true or false")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(f"{noun} '{path}' = {value!r}; expected an integer")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise error(f"{noun} '{path}' = {value!r}; expected a number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise error(f"{noun} '{path}' = {value!r}; expected a string")
        return value
    raise TypeError(f"unsupported {noun} type {hint} at {path}")


def toml_text(data: dict[str, Any]) -> str:
    """``data`` (nested dicts of strings, numbers, booleans and lists of them, and lists of
    such dicts: arrays of tables) as TOML.

    The inverse of :func:`read_toml` for what parameter objects' :meth:`Params.to_dict`
    gives, so a changed copy of a config or recipe can be written for a tool to read.
    """
    def value(v: Any, where: str) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            if not math.isfinite(v):
                return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v, ensure_ascii=False)  # JSON's escapes are TOML's
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x, where) for x in v) + "]"
        raise TypeError(f"{where}: {type(v).__name__} has no TOML form here")

    def tables(v: Any) -> bool:  # an array of tables, such as a recipe's generations
        return isinstance(v, (list, tuple)) and bool(v) and all(isinstance(x, dict) for x in v)

    def table(d: dict[str, Any], prefix: str) -> list[str]:
        lines = [f"{k} = {value(v, prefix + k)}" for k, v in d.items()
                 if not isinstance(v, dict) and not tables(v)]
        for k, v in d.items():
            name = f"{prefix}{k}"
            if isinstance(v, dict):
                lines += ["", f"[{name}]", *table(v, name + ".")]
            elif tables(v):
                for item in v:
                    lines += ["", f"[[{name}]]", *table(item, name + ".")]
        return lines

    return "\n".join(table(data, "")).lstrip("\n") + "\n"
