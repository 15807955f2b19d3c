"""Closed-loop simulation: the compiled control loop and its configuration, joint references, result summaries."""

from . import loop, references, summaries
from .loop import (
    CONTROLLERS,
    INTEGRATORS,
    KALMAN,
    REPORT_KD,
    REPORT_KI,
    REPORT_KP,
    ControlConfig,
    ControlError,
    JointSummary,
    SimResult,
    SimulationError,
    default_gains,
    load_control,
    simulate,
    summarize,
    validate_config,
)
from .references import default_home, effective_rate, reference, smooth_reference
from .summaries import (
    REPORT_RATES,
    SETTLE,
    JointLabel,
    Overall,
    RateComparison,
    compare_rates,
    control_rate,
    describe,
    joint_labels,
    overall,
    rate_label,
    summary_dict,
    summary_table,
)

__all__ = ["CONTROLLERS", "INTEGRATORS", "KALMAN", "REPORT_KD", "REPORT_KI", "REPORT_KP", "REPORT_RATES", "SETTLE",
           "ControlConfig", "ControlError", "JointLabel", "JointSummary", "Overall", "RateComparison", "SimResult",
           "SimulationError", "compare_rates", "control_rate", "default_gains", "default_home", "describe",
           "effective_rate", "joint_labels", "load_control", "loop", "overall", "rate_label", "reference",
           "references", "simulate", "smooth_reference", "summaries", "summarize", "summary_dict", "summary_table",
           "validate_config"]
