"""Drawing (matplotlib, imported lazily): the robot scene and animations, the Tk viewer, time-series plots."""

from . import timeseries, viz
from .timeseries import envelope, figure, plot_rates, plot_result
from .viz import Scene, animate, plot_joints, render

__all__ = ["Scene", "animate", "envelope", "figure", "plot_joints", "plot_rates", "plot_result", "render",
           "timeseries", "viz"]
