"""The bodies by name: ``get_body(name, **params)``, ``BODIES`` and ``body_from_config``.

A body is added here, by its name and its class (docs/bodies.md): a class with
``create(**params)`` (checks the parameters, one-line ConfigError) and
``from_config(body_section)`` (the body of a ``[body]`` config section), whose instances
implement :class:`mjgoals.body.interface.Body`.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any

from mjgoals.body.interface import Body
from mjgoals.body.planar import PlanarBody
from mjgoals.body.upper_body.body import UpperBodyBody
from mjgoals.config import ConfigError

__all__ = ["BODIES", "body_from_config", "body_from_record", "body_record", "get_body"]

_CLASSES = MappingProxyType({PlanarBody.name: PlanarBody, UpperBodyBody.name: UpperBodyBody})

BODIES: tuple[str, ...] = tuple(_CLASSES)
"""The names of the bodies :func:`get_body` builds (the choices of ``body.name``)."""


def _body_class(name: Any) -> Any:
    cls = _CLASSES.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ConfigError(f"unknown body {name!r}; known bodies: {', '.join(BODIES)}")
    return cls


def get_body(name: str = "planar", **params: Any) -> Body:
    """The body ``name`` built with ``params`` (its keyword arguments, docs/bodies.md); an
    unknown name or a bad parameter is a one-line ConfigError (the unknown name's lists the
    known bodies)."""
    return _body_class(name).create(**params)


def body_from_config(cfg: Any) -> Body:
    """The body of a run's config (a :class:`mjgoals.config.Config`): ``body.name`` built from
    the ``[body]`` settings it takes (the planar body: ``sensor_layout``, ``contacts``,
    ``substeps``; the upper body: ``substeps``, ``neck``)."""
    return _body_class(cfg.body.name).from_config(cfg.body)


def body_record(body: Body) -> dict[str, Any]:
    """``{"name": ..., "params": {...}}``: what a run directory records of its body (JSON)."""
    return {"name": body.name, "params": dict(body.params)}


def body_from_record(record: Any) -> Body:
    """The body of a :func:`body_record` (as read back from JSON); a malformed record or a bad
    body is a one-line ConfigError."""
    if (
        not isinstance(record, dict)
        or not isinstance(record.get("name"), str)
        or not isinstance(record.get("params", {}), dict)
    ):
        raise ConfigError(
            f"a body record must be {{'name': str, 'params': {{...}}}}, got {record!r:.80}"
        )
    return get_body(record["name"], **record.get("params", {}))
