"""The welding application: seams and their files, the path planner, plan execution in the loop, motor sizing."""

from . import execution, motors, planner, seams
from .execution import Execution, execute
from .motors import CatalogueError, SizingResult
from .planner import Plan, PlannerConfig, PlanningError, Segment, plan
from .seams import Move, Seam, SeamError, Weave

__all__ = ["CatalogueError", "Execution", "Move", "Plan", "PlannerConfig", "PlanningError", "Seam", "SeamError",
           "Segment", "SizingResult", "Weave", "execute", "execution", "motors", "plan", "planner", "seams"]
