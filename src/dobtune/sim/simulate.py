"""Simulation of the closed loop: options and trajectories, the loop, the differentiable simulation.

The public names of sim.trajectory, sim.loop and sim.sensitivity, re-exported (imports as before).
"""
from __future__ import annotations

from dobtune.sim.loop import QUAD_NAMES, QUAD_SCALE, SENSITIVITY_SCALE, SIGNALS, ClosedLoop, Segment
from dobtune.sim.sensitivity import DifferentiableSimulation
from dobtune.sim.trajectory import SimOptions, Trajectory

__all__ = ["QUAD_NAMES", "QUAD_SCALE", "SENSITIVITY_SCALE", "SIGNALS", "ClosedLoop", "DifferentiableSimulation",
           "Segment", "SimOptions", "Trajectory"]
