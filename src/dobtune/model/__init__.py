"""The model layer: the quarter car, road profiles, disturbance observers, the synthesis recursion of the laws, comfort filters.

May import: the base modules (errors, _casadi, _files, interrupt) only; CasADi and numpy, never yaml, matplotlib or argparse.
"""
