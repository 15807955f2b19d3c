"""armgen.derive: robot model → SymPy derivation → generated C and CasADi.

Imports SymPy and Jinja2; the runtime (``armgen.runtime``) never imports this
package.
"""

from .model import (
           Box,
           Drive,
           Inertial,
           Joint,
           Limits,
           ModelError,
           Pose,
           RobotBuilder,
           RobotModel,
           load_model,
           parse_model,
)

__all__ = ["Box", "Drive", "Inertial", "Joint", "Limits", "ModelError", "Pose", "RobotBuilder", "RobotModel",
           "load_model", "parse_model"]
