"""The scenario's ``[planning]`` table: how the waypoints are found.

Kept apart from ``planning.py`` so that ``scenario.py`` can import it without pulling in
the planners (networkx) or creating an import cycle.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AllowInfNan, BaseModel, ConfigDict, Field, Strict

Real = Annotated[float, Strict(), AllowInfNan(False)]


class PlanningConfig(BaseModel):
    """``method = "manual"`` (the default) flies ``mission.waypoints`` as given, the report's
    way; ``"visibility"`` and ``"grid"`` compute the route and replace them."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Literal["manual", "visibility", "grid"] = "manual"
    clearance: Real | None = Field(
        None, gt=0, description="m, from the point r to obstacles and walls; default arm + margin"
    )
    margin: Real = Field(0.05, ge=0, description="m: a flown footprint clearance below this fails")
    verify: Annotated[bool, Strict()] = Field(True, description="fly the plan, re-plan if unclear")
    grid_resolution: Real = Field(0.05, gt=0, description="m, cell size of the 'grid' planner")
    max_tries: Annotated[int, Strict()] = Field(5, ge=1, le=50, description="flights to verify")
