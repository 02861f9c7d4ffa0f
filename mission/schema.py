"""The JSON Schema (draft 2020-12) of mission files, from the format's own declaration."""

from __future__ import annotations

from .fields import Section
from .guards import GUARD_KINDS
from .catalog import Catalog, using
from .declarations import document_section
from .loader import resolve_state_class


def guards_schema() -> dict:
    """``guards:``: each guard is one of the kinds of :mod:`mission.guards` (its
    name is its kind, or it says ``kind:``)."""
    kinds = []
    for name, guard in GUARD_KINDS.items():
        kind = Section(guard.Params, what=f"a {name} guard").json_schema()
        kind["description"] = (guard.__doc__ or name).strip()
        kinds.append(kind)
    return {"anyOf": [{"type": "object", "additionalProperties": {"anyOf": kinds}},
                      {"type": "null"}]}

SCHEMA_ID = "https://github.com/diverid/diverid/mission.schema.json"


def mission_schema(catalog: Catalog | None = None) -> dict:
    """The schema editors use to complete and check mission YAML files, for
    the parts ``catalog`` has (default: the installation's).

    The registered state classes' parameters are checked through
    ``if class == X then params`` clauses; custom classes (import paths)
    accept any params mapping here (``diverid validate`` checks them).
    """
    if catalog is None:
        from .builtins import default_catalog
        catalog = default_catalog()
    with using(catalog):
        return _mission_schema(catalog)


def _mission_schema(catalog: Catalog) -> dict:
    schema = document_section(catalog.vehicle_configs(), catalog.mission_sections()).json_schema()
    state_schema = schema["properties"]["states"]["additionalProperties"]
    clauses = []
    for short in catalog.states:
        cls, _ = resolve_state_class(short, catalog=catalog)
        params = Section(cls.Params, what=f"the parameters of {short}").json_schema()
        then: dict = {"properties": {"params": {"anyOf": [params, {"type": "null"}]}}}
        if getattr(cls, "terminal", False):
            then["not"] = {"anyOf": [{"required": ["transitions"]}, {"required": ["timeout"]}]}
        clauses.append({"if": {"properties": {"class": {"const": short}}, "required": ["class"]},
                        "then": then})
    state_schema["allOf"] = clauses
    for where in (schema["properties"], state_schema["properties"]):
        described = where["guards"].get("description")
        where["guards"] = {**guards_schema(), "description": described}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": SCHEMA_ID,
            "title": "diverid mission", **schema}
