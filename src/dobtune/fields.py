"""One source for defaults, units and descriptions: dataclass fields with metadata.

Every user-facing setting is a dataclass field declared with :func:`param`; the study schema,
the JSON Schema, argparse defaults and help all read it from there (never a second copy):

    @dataclass(frozen=True)
    class Limits:
        travel: float = param(0.08, unit="m", doc="|suspension travel| bound")

:func:`spec` gives a field's default, unit, description and choices; :func:`specs` all of a
class's. The base layer: imports nothing of dobtune.
"""
from __future__ import annotations

import dataclasses
from dataclasses import MISSING, dataclass

_KEY = "dobtune"


@dataclass(frozen=True)
class FieldSpec:
    """What a setting is: its name, default, unit (SI, None when dimensionless), a description,
    and its allowed values (None: any the type allows)."""

    name: str
    default: object
    unit: str | None
    doc: str
    choices: tuple | None = None

    def help(self):
        """Text for an option's help: the description, the unit and the default."""
        unit = f" [{self.unit}]" if self.unit else ""
        return f"{self.doc}{unit} (default {self.default!r})" if self.default is not None else f"{self.doc}{unit}"


def param(default=MISSING, *, doc, unit=None, choices=None, default_factory=MISSING, **kwargs):
    """A dataclass field carrying its unit, description and allowed values in its metadata."""
    meta = {_KEY: {"unit": unit, "doc": doc, "choices": tuple(choices) if choices is not None else None}}
    if default_factory is not MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta, **kwargs)
    return dataclasses.field(default=default, metadata=meta, **kwargs)


def spec(cls, name):
    """The :class:`FieldSpec` of field ``name`` of dataclass ``cls`` (KeyError if it has none)."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return _spec(f)
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def specs(cls):
    """{name: FieldSpec} of every field of ``cls`` declared with :func:`param`, in order."""
    return {f.name: _spec(f) for f in dataclasses.fields(cls) if _KEY in f.metadata}


def default(cls, name):
    """The default value of field ``name`` of ``cls``."""
    return spec(cls, name).default


def _spec(f):
    meta = f.metadata.get(_KEY)
    if meta is None:
        raise KeyError(f"field {f.name!r} was not declared with dobtune.fields.param")
    if f.default is not MISSING:
        value = f.default
    elif f.default_factory is not MISSING:
        value = f.default_factory()
    else:
        value = None
    return FieldSpec(f.name, value, meta["unit"], meta["doc"], meta["choices"])
