"""The analysis layer: frequency response and stationary random-road metrics, the implementation model (sampled control, actuator, sensors), the physical limit (full-preview QP).

May import: sim, model and the base modules; never yaml, matplotlib or argparse.
"""
