"""`make demo`: the paper's bump, four designs side by side (interim, until studies land).

The scaled dobc design keeps the paper's c_i = 40 and lambda_j = 200 1/s and takes eps_j = 1:
the largest round value inside the theorem's condition lambda1/omega > 3*eps1
(200/51.7 = 3.87 > 3), and its largest feedback gain (1.5e9) is far below the 1e12 cap.
"""
import os
import sys

from .cli import simulation_table
from .design import Gains
from .evaluation import evaluate
from .plots import plot_evaluations


def main(out="results/demo"):
    paper = Gains()
    chosen = Gains(eps=(1.0, 1.0))
    evals = [evaluate("passive", paper), evaluate("backstepping", paper),
             evaluate("dobc", paper, "physical"), evaluate("dobc", chosen, "scaled")]
    print("The paper's bump (r = 0.025*(1 - cos(8*pi*t)), 0.5 <= t < 0.75 s), published car, T = 3 s.")
    print("dobc (scaled) uses c = 40, lambda = 200, eps = 1: see src/dobtune/demo.py for why.\n")
    print(simulation_table(evals))
    paths = plot_evaluations(evals, out)
    print("\nfigures:\n  " + "\n  ".join(os.path.relpath(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
