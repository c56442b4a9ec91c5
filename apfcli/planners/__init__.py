"""The planner registry: planner names mapped to ``"module:Class"`` strings, imported on first use.

Built-in planners are listed here; a third-party package adds its own through the entry-point group
``apfcli.planners`` (``name = "package.module:Class"``) without touching apf. Nothing is imported until a
planner is asked for by name, so worker processes can re-import a planner from its name alone.
"""

from __future__ import annotations

import importlib
from functools import lru_cache
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.planners.base import Planner

ENTRY_POINT_GROUP = "apfcli.planners"

BUILTIN_PLANNERS: dict[str, str] = {
    "classic": "apfcli.planners.classic:ClassicPlanner",
    "follow-wall": "apfcli.planners.follow_wall:FollowWallPlanner",
    "boot-point": "apfcli.planners.boot_point:BootPointPlanner",
    "potential-flow": "apfcli.planners.potential_flow:PotentialFlowPlanner",
}

# The format's default planner is `potential-flow`; until it is registered, `classic` stands in.
FORMAT_DEFAULT_PLANNER = "potential-flow"


class UnknownPlannerError(LookupError):
    """A planner name that neither apf nor an installed plug-in provides."""


class InvalidPlannerError(TypeError):
    """A registered name whose ``"module:Class"`` does not import, or is not a :class:`Planner` subclass."""


class ShadowedPlannerWarning(UserWarning):
    """A plug-in planner whose name is already taken (by a built-in planner or an earlier plug-in)."""


@lru_cache(maxsize=1)
def planner_specs() -> dict[str, str]:
    """Every known planner name and its ``"module:Class"`` string; built-ins win over plug-ins, and a
    plug-in that a name already taken hides is reported (:class:`ShadowedPlannerWarning`)."""
    import warnings
    from importlib.metadata import entry_points

    specs = dict(BUILTIN_PLANNERS)
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        if entry.name in specs:
            if specs[entry.name] != entry.value:
                warnings.warn(
                    f"the planner plug-in {entry.name!r} ({entry.value}) is ignored: the name is already "
                    f"taken by {specs[entry.name]}",
                    ShadowedPlannerWarning,
                    stacklevel=2,
                )
            continue
        specs[entry.name] = entry.value
    return specs


def planner_names() -> list[str]:
    return list(planner_specs())


def default_planner_name() -> str:
    """The planner used when a scenario names none."""
    return FORMAT_DEFAULT_PLANNER if FORMAT_DEFAULT_PLANNER in planner_specs() else "classic"


def load_planner_class(name: str) -> type[Planner]:
    """Import and return the planner class registered under ``name``."""
    specs = planner_specs()
    if name not in specs:
        raise UnknownPlannerError(f"unknown planner {name!r}; known planners: {', '.join(specs)}")
    module_name, _, class_name = specs[name].partition(":")
    try:
        planner_class = getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError) as error:
        raise InvalidPlannerError(f"planner {name!r} ({specs[name]}) cannot be imported: {error}") from None
    from apfcli.planners.base import Planner

    if not (isinstance(planner_class, type) and issubclass(planner_class, Planner)):
        raise InvalidPlannerError(
            f"planner {name!r} ({specs[name]}) is not a subclass of apfcli.planners.base.Planner"
        )
    return planner_class
