"""Frozen, validated parameter dataclasses and their TOML / ``--set`` plumbing.

Parameters in the lab are ``@dataclass(frozen=True)`` classes whose
``__post_init__`` calls the ``check_*`` helpers below, so that a bad value is
refused where it is defined, with a message that names the field, the value and
what is allowed.  Nested dataclasses form an experiment's configuration;
:func:`from_mapping` builds one from a TOML table (unknown keys rejected, with
the closest valid key suggested), :func:`override` applies a dotted
``key=value`` from the command line, and :func:`to_mapping` /
:func:`dump_toml` write the fully resolved configuration back.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import re
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from vsbase.errors import ParameterError

__all__ = [
    "check_finite", "check_positive", "check_nonnegative", "check_range", "check_int", "check_choice",
    "MAX_FRAME_RATE_HZ", "check_frame_rate",
    "exposure_fits", "check_multiple", "from_mapping", "to_mapping", "valid_keys", "parse_assignment", "override",
    "load_toml", "dump_toml"
]

# ----------------------------------------------------------------------------- checks


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _as_float(value: Any) -> float | None:
    """``float(value)`` for a real number (not a bool), None otherwise (or if it overflows)."""
    if not _is_real(value):
        return None
    try:
        return float(value)
    except (OverflowError, ValueError, TypeError):
        return None


def _short(value: Any, limit: int = 80) -> str:
    """``repr(value)``, shortened for messages."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def check_finite(name: str, value: Any) -> float:
    """Return ``value`` as float, or raise ParameterError if it is not a finite real."""
    v = _as_float(value)
    if v is None or not math.isfinite(v):
        raise ParameterError(f"{name} = {_short(value)} is not allowed: expected a finite number", key=name)
    return v


def check_positive(name: str, value: Any) -> float:
    """Finite and strictly positive."""
    v = check_finite(name, value)
    if v <= 0.0:
        raise ParameterError(f"{name} = {value!r} is not allowed: expected a finite number > 0", key=name)
    return v


def check_nonnegative(name: str, value: Any) -> float:
    """Finite and >= 0."""
    v = check_finite(name, value)
    if v < 0.0:
        raise ParameterError(f"{name} = {value!r} is not allowed: expected a finite number >= 0", key=name)
    return v


def check_range(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False,
                hi_open: bool = False) -> float:
    """Finite and within ``[lo, hi]`` (ends open when asked)."""
    v = check_finite(name, value)
    bad_lo = v <= lo if lo_open else v < lo
    bad_hi = v >= hi if hi_open else v > hi
    if bad_lo or bad_hi:
        interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise ParameterError(f"{name} = {value!r} is not allowed: expected a number in {interval}", key=name)
    return v


#: the largest frame rate accepted anywhere [1/s]: a camera's, a replay's ``--fps``, a video container's
MAX_FRAME_RATE_HZ = 1e5


def check_frame_rate(name: str, value: Any) -> float:
    """A frame rate [1/s]: finite, in ``(0, MAX_FRAME_RATE_HZ]``."""
    return check_range(name, value, 0.0, MAX_FRAME_RATE_HZ, lo_open=True)


def check_int(name: str, value: Any, lo: int | None = None, hi: int | None = None) -> int:
    """An integer (not a bool) within the optional bounds."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"{name} = {value!r} is not allowed: expected an integer", key=name)
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        lo_s = "-inf" if lo is None else str(lo)
        hi_s = "inf" if hi is None else str(hi)
        raise ParameterError(f"{name} = {value!r} is not allowed: expected an integer in [{lo_s}, {hi_s}]", key=name)
    return v


def check_choice(name: str, value: Any, choices: typing.Iterable[Any]) -> Any:
    """One of ``choices`` (a bool is not taken for 1 or 0 unless the choices are bools)."""
    choices = tuple(choices)
    bool_mismatch = isinstance(value, bool) and not any(isinstance(c, bool) for c in choices)
    if bool_mismatch or value not in choices:
        raise ParameterError(
            f"{name} = {value!r} is not allowed: expected one of {', '.join(map(repr, choices))}", key=name)
    return value


def exposure_fits(exposure_s: float, fps: float) -> bool:
    """The exposure rule: ``exposure_s ≤ 1/fps`` [s] (a relative 1e-9 allowance for the float division).

    The one definition behind the camera's and the experiments' checks (a frame
    cannot expose for longer than its period).
    """
    return exposure_s <= 1.0 / fps * (1 + 1e-9)


def check_multiple(name: str, period: float, base: float, base_name: str = "physics_dt_s",
                   rel_tol: float = 1e-9) -> int:
    """Return ``period / base`` as an integer, or refuse a period that is not a multiple of ``base``."""
    n = period / base
    k = round(n) if math.isfinite(n) else 0
    if k < 1 or abs(n - k) > rel_tol * max(1.0, n):
        raise ParameterError(
            f"{name} = {period!r} s is not allowed: it must be a positive integer multiple of "
            f"{base_name} = {base!r} s (it is {n:.6g} times it)", key=name)
    return int(k)


# ----------------------------------------------------------------------------- mapping


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _closest(name: str, candidates: typing.Iterable[str], cutoff: float) -> str | None:
    """The candidate closest to ``name``, ignoring case (``Camera.FPS`` finds ``camera.fps``)."""
    by_lower = {c.lower(): c for c in candidates}
    close = difflib.get_close_matches(name.lower(), list(by_lower), n=1, cutoff=cutoff)
    return by_lower[close[0]] if close else None


def _unknown_key(key: Any, valid: typing.Iterable[str], *, table: bool = False) -> ParameterError:
    """The error for an unknown (dotted) key: the closest valid key, then the valid keys of its table.

    ``table=True`` when the unknown key was given a table (``[cameras]`` in a TOML
    file): the closest *table* is suggested, not a key inside one.
    """
    key = str(key)
    valid = sorted(valid)
    tables = sorted({k.rsplit(".", 1)[0] for k in valid if "." in k})
    if key in tables:  # a table given a value: ``--set camera=5``
        inside = [k for k in valid if k.startswith(key + ".")]
        return ParameterError(f"{key!r} is a table, not a value: set one of its keys ({', '.join(inside)})")
    if table:
        close_table = _closest(key, tables, 0.5)
        hint = f"; did you mean [{close_table}]?" if close_table else ""
        return ParameterError(f"unknown table [{key}]{hint} (valid tables: {', '.join(tables) or 'none'})")
    close = _closest(key, valid, 0.5)
    if close is None:  # a misspelt table name: compare the last part within every table
        last = key.rsplit(".", 1)[-1]
        by_leaf = {k.rsplit(".", 1)[-1]: k for k in valid}
        leaf = _closest(last, by_leaf, 0.8)
        close = by_leaf[leaf] if leaf else None
    hint = f"; did you mean {close!r}?" if close else ""
    table_name = key.rsplit(".", 1)[0] if "." in key else ""
    same = [k for k in valid if table_name and k.startswith(table_name + ".")]
    listed = same or valid
    where = f"valid keys in [{table_name}]" if same else "valid keys"
    return ParameterError(f"unknown key {key!r}{hint} ({where}: {', '.join(listed)})")


def _coerce(name: str, value: Any, tp: Any) -> Any:
    """Convert a TOML value (or a string from ``--set``) to the annotated type ``tp``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null", "")):
            if type(None) in args:
                return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(name, value, arg)
            except ParameterError as exc:
                errors.append(str(exc))
        raise ParameterError(errors[0] if errors else f"{name} = {value!r} is not allowed")
    if origin is typing.Literal:
        args = typing.get_args(tp)
        return check_choice(name, value, args)
    if origin in (tuple, list):
        args = typing.get_args(tp)
        if isinstance(value, str):
            text = value.strip().strip("[]()")
            value = [v.strip() for v in text.split(",") if v.strip()] if text else []
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{name} = {_short(value)} is not allowed: expected a list")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ParameterError(
                    f"{name} = {_short(value)} is not allowed: expected {len(args)} values, "
                    f"got {len(value)}")
            return tuple(_coerce(f"{name}[{i}]", v, a) for i, (v, a) in enumerate(zip(value, args)))
        elem = args[0] if args else Any
        out = [_coerce(f"{name}[{i}]", v, elem) for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "0", "no", "off"):
            return False
        if isinstance(value, numbers.Integral) and value in (0, 1):
            return bool(value)
        raise ParameterError(f"{name} = {_short(value)} is not allowed: expected true or false")
    if tp is int:
        if isinstance(value, str):
            try:
                value = int(value.strip())
            except ValueError:
                raise ParameterError(f"{name} = {_short(value)} is not allowed: expected an integer") from None
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        return check_int(name, value)
    if tp is float:
        if isinstance(value, str):
            try:
                value = float(value.strip())
            except ValueError:
                raise ParameterError(f"{name} = {value!r} is not allowed: expected a number") from None
        v = None if isinstance(value, bool) else _as_float(value)
        if v is None:
            raise ParameterError(f"{name} = {_short(value)} is not allowed: expected a number")
        return v
    if tp is str:
        if not isinstance(value, str):
            raise ParameterError(f"{name} = {_short(value)} is not allowed: expected a string")
        return value
    return value


# a bare field name as code writes it: followed by " =" or "[", or an identifier with "_" or a digit
# (never an English word such as the gain "a" in "expected a finite number")
_FIELD_RE = re.compile(r"(?<![\w./\[])([A-Za-z_]\w*(?=\s=|\[)|[A-Za-z]\w*[_\d]\w*)(?![\w(])")


def from_mapping(cls: type, mapping: Mapping[str, Any], *, base: Any = None, prefix: str = "") -> Any:
    """Build the dataclass ``cls`` from a (nested) mapping.

    Keys absent from ``mapping`` take their value from ``base`` (an instance of
    ``cls``) or from the field's default.  Unknown keys raise ParameterError
    naming the dotted key and suggesting the closest valid one.
    """
    if not isinstance(mapping, Mapping):
        raise ParameterError(f"{prefix.rstrip('.') or 'configuration'} = {_short(mapping)} is not allowed: "
                             "expected a table")
    hints = _field_types(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in mapping:
        if not isinstance(key, str) or key not in fields:
            raise _unknown_key(prefix + str(key), [prefix + k for k in valid_keys(cls)],
                               table=isinstance(mapping[key], Mapping))
    kwargs: dict[str, Any] = {}
    for name, _f in fields.items():
        tp = hints[name]
        dotted = prefix + name
        if name in mapping:
            value = mapping[name]
            if _is_dataclass_type(tp):
                sub_base = getattr(base, name) if base is not None else None
                kwargs[name] = from_mapping(tp, value, base=sub_base, prefix=dotted + ".")
            else:
                kwargs[name] = _coerce(dotted, value, tp)
        elif base is not None:
            kwargs[name] = getattr(base, name)
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        if prefix:  # the class names its own fields bare: give them the dotted key the user wrote
            msg = _FIELD_RE.sub(lambda m: prefix + m.group(1) if m.group(1) in fields else m.group(0), str(exc))
            if msg != str(exc) or not msg.startswith(prefix):
                raise ParameterError(msg if msg.startswith(prefix) else f"{prefix}{msg}") from None
        raise
    except TypeError as exc:  # a required field is missing
        raise ParameterError(f"{prefix.rstrip('.') or cls.__name__}: {exc}") from None


def to_mapping(obj: Any) -> dict[str, Any]:
    """The nested dict of a (nested) parameter dataclass, ready for TOML or JSON."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = to_mapping(value)
        elif isinstance(value, tuple):
            out[f.name] = list(value)
        else:
            out[f.name] = value
    return out


def valid_keys(cls: type, prefix: str = "") -> list[str]:
    """Every dotted leaf key of the dataclass ``cls``."""
    hints = _field_types(cls)
    keys: list[str] = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        tp = hints[f.name]
        if _is_dataclass_type(tp):
            keys.extend(valid_keys(tp, prefix + f.name + "."))
        else:
            keys.append(prefix + f.name)
    return keys


def parse_assignment(text: str, option: str = "--set", example: str = "controller.k3=0") -> tuple[str, str]:
    """Split ``"key=value"`` from the command line (``option`` and ``example`` name it in errors)."""
    if "=" not in text:
        form = "KEY=VALUE" if option == "--set" else "KEY=V1,V2,..."
        raise ParameterError(f"{option} {text!r} is not allowed: expected {form}, e.g. {example}")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ParameterError(f"{option} {text!r} is not allowed: the key is empty, e.g. {example}")
    return key, value.strip()


def override(obj: Any, assignments: Mapping[str, Any]) -> Any:
    """Apply dotted ``{key: value}`` assignments to a nested parameter dataclass.

    Values may be strings (parsed to the field's type) or already typed.  The
    result is re-validated through each dataclass's ``__post_init__``.
    """
    nested: dict[str, Any] = {}
    leaves = set(valid_keys(type(obj)))
    for key, value in assignments.items():
        if not isinstance(key, str) or key not in leaves:
            raise _unknown_key(key, leaves)
        node = nested
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return from_mapping(type(obj), nested, base=obj)


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, with errors naming the file."""
    p = Path(path)
    if not p.exists():
        raise ParameterError(f"config file {str(p)!r} does not exist")
    if not p.is_file():
        raise ParameterError(f"config file {str(p)!r} is not a file (a directory?): give a .toml file")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"config file {str(p)!r} is not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ParameterError(f"config file {str(p)!r} is not valid TOML: it is not UTF-8 text "
                             f"({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ParameterError(f"config file {str(p)!r} cannot be read: {exc.strerror or exc}") from None


_TOML_ESCAPES = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\t": "\\t", "\r": "\\r"}


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        return '"' + "".join(_TOML_ESCAPES.get(ch) or (f"\\u{ord(ch):04x}" if ord(ch) < 0x20 or ord(ch) == 0x7F
                                                      else ch) for ch in value) + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def dump_toml(mapping: Mapping[str, Any], header: str = "") -> str:
    """Serialise a nested dict of scalars and lists as TOML (``None`` values are left out)."""
    lines: list[str] = [f"# {line}" for line in header.splitlines()] if header else []

    def table(prefix: str, m: Mapping[str, Any]) -> None:
        scalars = [(k, v) for k, v in m.items() if not isinstance(v, Mapping)]
        tables = [(k, v) for k, v in m.items() if isinstance(v, Mapping)]
        if prefix and scalars:
            lines.append("")
            lines.append(f"[{prefix}]")
        for k, v in scalars:
            if v is None:
                lines.append(f"# {k} = (none)")
            else:
                lines.append(f"{k} = {_toml_value(v)}")
        for k, v in tables:
            table(f"{prefix}.{k}" if prefix else k, v)

    table("", mapping)
    return "\n".join(lines) + "\n"
