"""The simulation layer: the closed loop, its CVODES integrators and sensitivities, metrics, realizability, evaluation of one design.

May import: model and the base modules; never yaml, matplotlib or argparse.
"""
