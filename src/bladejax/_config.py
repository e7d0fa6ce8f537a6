"""One serialisation of the static configuration objects (issue 23, item 4): the laws, `Disk`,
`Crack`, `SolveOptions`, the solvers, the sensors and the POD links, for netCDF attributes, TOML
tables and JSON alike.

Each class registers itself here (`@register`, in its own module), so there is one table of
them. `to_dict(obj)` gives plain values (the class name under `"type"`, then the fields,
recursively; tuples as lists) and `from_dict(d)` builds the object again, refusing a class or
a field it does not know by name, with the allowed ones. netCDF attributes are flat and hold
no booleans, None or lists: `flatten` and `unflatten` turn `to_dict`'s dict into the
`disk.<field>` / `options.<field>` attributes of a results file and back.

A basic: it imports nothing of bladejax, so every layer can register its classes.
"""

import dataclasses
import types
from collections.abc import Callable

import numpy as np

TYPE = "type"

_CLASSES: dict[str, type] = {}  # every name a class is known by (its own, aliases) → class
_NAMES: dict[type, str] = {}  # class → the name `to_dict` writes
_ENCODERS: dict[type, Callable] = {}  # class → its own `to_dict`, where not its fields
# Classes made from a name of another library's family (a diffrax solver class name), as
# (the class they make, name → a constructor or None, how to describe the names in errors).
_FAMILIES: list[tuple[type, Callable, str]] = []


def register(cls=None, *, name: str | None = None, aliases: tuple[str, ...] = (),
             encode: Callable | None = None):
    """Register a configuration class (a class decorator): `to_dict` writes `name` (default
    the class name), `from_dict` accepts it, the class name and `aliases` (shorter TOML
    spellings). `encode(obj) -> dict` replaces the default dict of its fields: the class is
    then written under the names `encode` gives and read back through a family of them
    (`register_family`), not by its own name."""

    def add(cls):
        for key in () if encode else (name or cls.__name__, cls.__name__, *aliases):
            if _CLASSES.setdefault(key, cls) is not cls:
                raise ValueError(f"configuration name {key!r} is taken by "
                                 f"{_CLASSES[key].__name__}")
        _NAMES[cls] = name or cls.__name__
        if encode is not None:
            _ENCODERS[cls] = encode
        return cls

    return add if cls is None else add(cls)


def register_family(cls: type, lookup: Callable, describe: str) -> None:
    """Names that `lookup(name)` turns into a constructor of `cls` objects (or None), for a
    family of classes that are not ours to register one by one; `describe` names them."""
    _FAMILIES.append((cls, lookup, describe))


def name_of(obj) -> str:
    """The name `to_dict` writes for `obj`'s class (its class name if it is not registered:
    a user's own subclass, for a label)."""
    return _NAMES.get(type(obj), type(obj).__name__)


def _init_fields(cls) -> tuple:
    return tuple(f for f in dataclasses.fields(cls) if f.init)


def _is_config(annotation) -> bool:
    """Whether a field annotated so holds a configuration object (a nested dict)."""
    return (isinstance(annotation, type) and not isinstance(annotation, types.GenericAlias)
            and annotation not in (bool, int, float, str, tuple, list))


def _plain(value, where: str):
    if type(value) in _NAMES:
        return to_dict(value)
    if isinstance(value, (tuple, list)):
        return [_plain(v, where) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    arr = np.asarray(value)  # numpy and jax scalars
    if arr.ndim == 0 and arr.dtype.kind in "biuf":
        return arr.item()
    raise TypeError(f"{where} = {value!r} ({type(value).__name__}) cannot be written: allowed "
                    "numbers, strings, booleans, None, sequences of them and registered "
                    "configuration objects.")


def to_dict(obj) -> dict:
    """`obj` (a registered configuration object) as plain values: `{"type": its name, field:
    value, ...}`, nested objects as dicts, tuples as lists, numpy and jax scalars as Python
    numbers (JSON-, TOML- and, through `flatten`, netCDF-safe)."""
    cls = type(obj)
    if cls not in _NAMES:
        raise TypeError(f"{cls.__name__} is not a configuration class: allowed "
                        f"{', '.join(sorted(c.__name__ for c in _NAMES))}.")
    if cls in _ENCODERS:
        return _ENCODERS[cls](obj)
    return {TYPE: _NAMES[cls], **{f.name: _plain(getattr(obj, f.name), f"{cls.__name__}.{f.name}")
                                  for f in _init_fields(cls)}}


def _allowed(base) -> list[str]:
    names = sorted(n for n, c in _CLASSES.items() if base is None or issubclass(c, base))
    names += [d for c, _, d in _FAMILIES if base is None or issubclass(c, base)]
    return names


def _maker(name, base):
    """(constructor, its field names or None for a family's) of the class called `name`, or
    (None, None)."""
    if not isinstance(name, str):
        return None, None
    cls = _CLASSES.get(name)
    if cls is not None:
        ok = base is None or issubclass(cls, base)
        return (cls, {f.name for f in _init_fields(cls)}) if ok else (None, None)
    for made, lookup, _ in _FAMILIES:
        make = lookup(name) if base is None or issubclass(made, base) else None
        if make is not None:
            return make, set()
    return None, None


def _nested(where: str, field: str) -> str:
    # "[disk]" → "[disk.tenon_law]" (a TOML table); "Disk" → "Disk.tenon_law"
    return f"{where[:-1]}.{field}]" if where.endswith("]") else f"{where}.{field}"


def _value(value, annotation, where):
    # A table where a number belongs is left for the class to refuse by the field's name.
    if isinstance(value, dict) and _is_config(annotation):
        return from_dict(value, annotation, where=where)
    if isinstance(value, list):
        return tuple(_value(v, None, where) for v in value)
    return value


def from_dict(d: dict, base: type | None = None, *, where: str = "") -> object:
    """The object `to_dict` wrote (or a TOML table of the same form: `type` = a registered
    name, then fields; missing fields take their defaults). `base`: the class it must be
    (e.g. a shroud law); `where`: what the dict is, for the messages (e.g. "[disk.shroud_law]").
    An unknown `type` or field is a ValueError naming it and the allowed ones; the values
    are then checked by the class itself."""
    if not isinstance(d, dict):
        raise TypeError(f"{where or 'configuration'} = {d!r} ({type(d).__name__}) has the wrong "
                        "type: allowed a table (dict) with a type key.")
    fields = dict(d)
    name = fields.pop(TYPE, None)
    make, names = _maker(name, base)
    if make is None:
        raise ValueError(f"{where + ' ' if where else ''}type = {name!r}: allowed "
                         f"{', '.join(_allowed(base))}.")
    unknown = sorted(set(fields) - names)
    if unknown:
        # "[disk] has no field 'lenght'" (a TOML table says what it is), "sensor exact has ..."
        label = where if where.endswith("]") else f"{where} {name}".strip()
        raise ValueError(f"{label} has no field {', '.join(map(repr, unknown))}; allowed: "
                         f"{', '.join(sorted(names)) or 'none'}.")
    kinds = {f.name: f.type for f in _init_fields(make)} if isinstance(make, type) else {}
    return make(**{k: _value(v, kinds[k], _nested(where or name, k)) for k, v in fields.items()})


def from_name(name, base: type, *, what: str) -> object:
    """The object of the class called `name` with its defaults (a solver given by name, a POD
    link); `what` names the argument in the ValueError if no class of `base` is called so."""
    make, _ = _maker(name, base)
    if make is None:
        raise ValueError(f"{what} = {name!r} is not allowed: allowed {', '.join(_allowed(base))}.")
    return make()


# ---- netCDF attributes -----------------------------------------------------------------------

def flatten(d: dict, prefix: str) -> dict:
    """`to_dict`'s dict as flat netCDF attributes: field `f` as `prefix.f`; a nested object's
    name as `prefix.f` and its fields as `prefix.f.<field>`; booleans as 0/1 and lists as
    comma-separated text (netCDF has neither). The top level's own name is not written: the
    reader knows what `prefix` holds (`unflatten`)."""
    out = {}
    for key, value in d.items():
        if key == TYPE:
            continue
        if isinstance(value, dict):
            out[f"{prefix}.{key}"] = value[TYPE]
            out.update(flatten(value, f"{prefix}.{key}"))
        elif isinstance(value, bool):
            out[f"{prefix}.{key}"] = int(value)
        elif isinstance(value, list):
            out[f"{prefix}.{key}"] = ",".join(map(repr, value))
        elif value is None:
            raise TypeError(f"{prefix}.{key} = None cannot be a netCDF attribute.")
        else:
            out[f"{prefix}.{key}"] = value
    return out


def _cast(annotation, value):
    """An attribute's value as read back (numpy scalars, 0/1, comma-separated text) as the
    field annotated `annotation` holds it."""
    if isinstance(value, np.generic):
        value = value.item()
    if annotation is bool:
        return bool(int(value))
    if isinstance(value, str) and (annotation is tuple or getattr(annotation, "__origin__", None)
                                   is tuple):
        return [float(x) for x in value.split(",") if x]
    return value


def unflatten(attrs: dict, prefix: str, name: str) -> dict:
    """The dict `flatten(to_dict(obj), prefix)` came from, for an object of the class called
    `name` (a field missing from `attrs` is left out: its default). Attributes under
    `prefix.` that name no field are ignored, as the readers before this one did."""
    make, _ = _maker(name, None)
    if make is None:
        raise ValueError(f"{prefix} = {name!r}: allowed {', '.join(_allowed(None))}.")
    out = {TYPE: name}
    for f in (_init_fields(make) if isinstance(make, type) else ()):
        key = f"{prefix}.{f.name}"
        if key in attrs:
            value = attrs[key]
            out[f.name] = (unflatten(attrs, key, str(value)) if _is_config(f.type)
                           else _cast(f.type, value))
    return out
