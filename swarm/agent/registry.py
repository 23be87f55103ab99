"""The algorithm registry: algorithms are registered by name, explicitly, with typed
parameters; an unknown name or parameter is an error that lists the valid ones."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:  # (the registry itself is light: the catalogue reads names through it)
    from swarm.agent.algorithm import Algorithm, Params


class AlgorithmError(ValueError):
    """An unknown algorithm name or an invalid parameter, with the valid choices."""


_REGISTRY: dict[str, type[Algorithm]] = {}
A = TypeVar("A", bound="type[Algorithm]")


#: an algorithm's name: it names folders of a grid (``runs/SCENARIO/SETTING/ALGO``), CSV
#: rows and key chunks, so no '/', space or control character
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


def register(cls: A) -> A:
    """Class decorator: make an algorithm available under ``cls.name``."""
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise AlgorithmError(f"algorithm name {name!r} ({cls.__qualname__}): 1 to 64 letters, "
                             f"digits, '.', '_' or '-', starting with a letter or digit (it "
                             f"names folders and rows)")
    if cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise AlgorithmError(f"algorithm name {cls.name!r} is registered twice")
    _REGISTRY[cls.name] = cls
    return cls


def registered_so_far() -> dict[str, type[Algorithm]]:
    """The algorithms registered by the modules imported so far, by name. The catalogue
    with the built-in ones loaded is :func:`swarm.algorithms.registered`."""
    return dict(sorted(_REGISTRY.items()))


def make_params(cls: type[Algorithm], values: dict[str, Any]) -> Params:
    """Validate ``values`` against the algorithm's parameter model."""
    from pydantic import ValidationError

    valid = ", ".join(f"{k} ({f.annotation.__name__ if isinstance(f.annotation, type) else f.annotation})"
                      for k, f in cls.params_type.model_fields.items()) or "none"
    unknown = sorted(set(values) - set(cls.params_type.model_fields))
    if unknown:
        raise AlgorithmError(
            f"algorithm {cls.name!r} has no parameter {', '.join(map(repr, unknown))}; valid: {valid}")
    try:
        return cls.params_type.model_validate(values)
    except ValidationError as err:
        from swarm.infra.names import shown

        e = err.errors()[0]
        loc = ".".join(str(p) for p in e["loc"])
        got = shown(repr(e.get("input")))
        raise AlgorithmError(
            f"algorithm {cls.name!r}: parameter {loc}: {e['msg']} (got {got})") from None
