"""dobtune: tune disturbance-observer-based backstepping-like control of an active quarter car.

The core (vehicle, road, observer, design, simulate, metrics) is built on CasADi and never
imports yaml, matplotlib or the CLI.
"""
__version__ = "0.1.0"

GAIN_NAMES = ("c1", "c2", "c3", "c4", "lambda1", "lambda2", "eps1", "eps2")
PAPER_GAINS = (40.0, 40.0, 40.0, 40.0, 200.0, 200.0, 0.001, 0.001)
