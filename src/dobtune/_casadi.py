"""Every CasADi call whose signature has changed between releases lives here.

CasADi 3.6 moved the integrator's time grid from options into arguments; 3.8 changed
``casadi.tools``. When the API moves again, this is the one file to touch.
"""
from __future__ import annotations

import casadi as ca

CASADI_VERSION = ca.__version__


def integrator(name, dae, t0, tout, *, reltol, abstol, max_num_steps=100000, sensitivity=None,
               extra=None):
    """A CVODES integrator on an output grid (CasADi >= 3.6 signature).

    Parameters
    ----------
    name : str
    dae : dict
        Keys 'x', 'p', 't', 'ode', 'quad' (SX).
    t0 : float
        Start time, s.
    tout : sequence of float
        Output times (> t0 or including t0), s.
    reltol, abstol : float
        CVODES tolerances.
    sensitivity : {'forward', 'adjoint'}, optional
        Preferred sensitivity method when the integrator is differentiated.
    """
    opts = {"reltol": reltol, "abstol": abstol, "max_num_steps": max_num_steps,
            "show_eval_warnings": False, "error_on_fail": True}
    if sensitivity == "forward":
        opts.update({"fsens_err_con": True})
    elif sensitivity == "adjoint":
        opts.update({"nfwd": 0} if False else {})
    if extra:
        opts.update(extra)
    return ca.integrator(name, "cvodes", dae, float(t0), [float(t) for t in tout], opts)


def ipopt(name, nlp, options):
    """IPOPT through ``casadi.nlpsol``; ``options`` are nlpsol options (with an 'ipopt' sub-dict)."""
    return ca.nlpsol(name, "ipopt", nlp, options)
