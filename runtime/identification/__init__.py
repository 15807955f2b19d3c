"""Dynamic identification: excitation trajectories, least squares on the base parameters, reports."""

from .excitation import (
                         ExcitationResult,
                         FourierExcitation,
                         condition_number,
                         optimise_excitation,
                         read_reference,
                         write_reference,
)

__all__ = ["ExcitationResult", "FourierExcitation", "condition_number", "optimise_excitation", "read_reference",
           "write_reference"]
