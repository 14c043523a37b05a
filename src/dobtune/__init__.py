"""dobtune: tune disturbance-observer-based backstepping-like control of an active quarter car.

The public API, imported on first use (``import dobtune`` loads no CasADi, yaml or matplotlib):

- the model: :class:`Vehicle`, :class:`Gains`, :class:`Design` (the law's synthesis), the roads
  :class:`Bump`, :class:`ISO8608`, :class:`SmoothStep`, :class:`SineSweep`, :class:`TableRoad`
  and :func:`read_road_csv`, and the registries :data:`CONTROLLERS` and :data:`ROADS`;
- simulation: :func:`evaluate` (derive, judge and simulate one design) and :class:`SimOptions`;
- tuning: :class:`TuningProblem`, :class:`Limits`, :class:`SolverSettings` and :func:`comparison`
  (tuned versus the paper's gains under the same limits); the tuning itself is
  :func:`dobtune.tune.tune` (``dobtune.tune`` is the tuning subpackage, so the function is not
  re-exported under its name here);
- analysis: :func:`transmissibility` and :func:`stationary_metrics` (frequency domain),
  :func:`physical_bound` and :class:`BoundLimits` (the least acc RMS any force achieves),
  :class:`Implementation` and :func:`assess` (a design on a sampled, delayed, noisy controller);
- studies: :func:`load_study`, :func:`run_study` and :func:`write_report`;
- errors: :class:`DobtuneError`, :class:`InputError`, :class:`SimulationError`.

The layers, what each may import, and how to add a controller family, a road or a metric:
``docs/architecture.md``. The command line is :mod:`dobtune.cli` (``dobtune --help``).
"""
import importlib
import os
import sys

__version__ = "0.1.0"

#: BLAS threads of numpy's and CasADi's OpenBLAS unless the environment says otherwise. Set here,
#: before either library is loaded (OpenBLAS reads it once, at load; worker processes inherit
#: it): the tool's linear algebra is on small matrices, where a second thread only waits for a
#: core. Measured on 2 shared cores (docs/implementation.md, "Cost"): the stationary metrics'
#: numpy evaluation 25-80x slower with OpenBLAS's default threads, the CasADi graph 1.5x.
BLAS_THREADS = "1"
if "numpy" not in sys.modules:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)

GAIN_NAMES = ("c1", "c2", "c3", "c4", "lambda1", "lambda2", "eps1", "eps2")
PAPER_GAINS = (40.0, 40.0, 40.0, 40.0, 200.0, 200.0, 0.001, 0.001)

#: public name -> the module that defines it (imported by :func:`__getattr__` on first use)
_API = {
    "Vehicle": "dobtune.model.vehicle",
    "Gains": "dobtune.model.design",
    "Design": "dobtune.model.design",
    "CONTROLLERS": "dobtune.model.design",
    "Road": "dobtune.model.road",
    "Bump": "dobtune.model.road",
    "ISO8608": "dobtune.model.road",
    "SmoothStep": "dobtune.model.road",
    "SineSweep": "dobtune.model.road",
    "TableRoad": "dobtune.model.road",
    "read_road_csv": "dobtune.model.road",
    "ROADS": "dobtune.model.road",
    "evaluate": "dobtune.sim.evaluation",
    "SimOptions": "dobtune.sim.simulate",
    "TuningProblem": "dobtune.tune",
    "Limits": "dobtune.tune",
    "SolverSettings": "dobtune.tune",
    "comparison": "dobtune.tune",
    "transmissibility": "dobtune.analysis.frequency",
    "stationary_metrics": "dobtune.analysis.frequency",
    "physical_bound": "dobtune.analysis.bound",
    "BoundLimits": "dobtune.analysis.bound",
    "Implementation": "dobtune.analysis.implementation",
    "assess": "dobtune.analysis.implementation",
    "load_study": "dobtune.study",
    "run_study": "dobtune.study.runner",
    "write_report": "dobtune.report",
    "DobtuneError": "dobtune.errors",
    "InputError": "dobtune.errors",
    "SimulationError": "dobtune.errors",
}

__all__ = ["__version__", "GAIN_NAMES", "PAPER_GAINS", *_API]


def __getattr__(name):
    """PEP 562: the public names are imported from their module on first use, so importing
    ``dobtune`` stays cheap and no import order can cycle through this file."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'dobtune' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
