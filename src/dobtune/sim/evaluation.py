"""One design on one car and road: derive, judge, simulate. What the CLI and the runner call."""
from __future__ import annotations

from dataclasses import dataclass

from dobtune import __version__
from dobtune._casadi import CASADI_VERSION
from dobtune.model.design import CONTROLLERS, Design, FamilyGains, Gains
from dobtune.sim.metrics import AGREEMENT_RTOL, GAIN_CAP, assess
from dobtune.model.road import Bump
from dobtune.sim.simulate import ClosedLoop, SimOptions
from dobtune.model.vehicle import Vehicle

#: the independent check's tolerances: the defaults tightened 100x, whatever the user's are (a
#: check that loosens with the user's tolerance verifies nothing). Measured on the paper's bump,
#: six families: 2e-9 to 1.4e-8 (relative) from a solution at reltol 1e-12, far inside the
#: 1e-5 it judges by (docs/verification.md)
CHECK_RELTOL = SimOptions().reltol / 100
CHECK_ABSTOL = SimOptions().abstol / 100
#: the relative agreement the check requires of every metric; fixed as well
VERIFY_RTOL = AGREEMENT_RTOL


def check_options(options):
    """The :class:`SimOptions` of the independent check of a run with ``options``: its horizon and
    grid, the fixed :data:`CHECK_RELTOL` / :data:`CHECK_ABSTOL`, 4x its step limit."""
    return SimOptions(options.t_end, options.dt, CHECK_RELTOL, CHECK_ABSTOL, options.max_num_steps * 4)


def tighten_hint(options):
    """The one-line fix of an unverified result run with ``options``: a tolerance looser than its
    default goes back to the default (every family agrees there, docs/verification.md); when
    none is, both go 100x tighter, not beyond the check's own; at the check's own, lower gains."""
    default = SimOptions()
    pairs = [(k, getattr(options, k), getattr(default, k), floor) for k, floor in
             (("reltol", CHECK_RELTOL), ("abstol", CHECK_ABSTOL))]
    loose = [(k, d) for k, v, d, _ in pairs if v > d]
    fix = loose or [(k, max(v / 100, floor)) for k, v, _, floor in pairs if v > floor]
    if not fix:
        return "rounding, not the tolerance, decides: lower the design's gains"
    return ("tighten the tolerances: " + " ".join(f"--{k} {v:g}" for k, v in fix) + " (in a study: "
            + ", ".join(f"solver.{k} {v:g}" for k, v in fix) + ")")


def unverified_reason(check, options):
    """The one-line reason of a result its check did not confirm (``check``: the Assessment's)."""
    return (f"unverified: its metrics differ by {check['max_relative_difference']:.1e} (relative) from "
            f"an independent re-simulation at reltol {check['reltol']:g}, abstol {check['abstol']:g}, "
            f"more than the {check['threshold']:g} allowed; {tighten_hint(options)}.")


@dataclass
class Evaluation:
    """A judged design and the settings that produced it.

    Attributes
    ----------
    controller, coordinates, observer : str
    gains : Gains
    theorem_conditions : bool or None
    assessment : Assessment
    loop : ClosedLoop
    options : SimOptions
    """

    controller: str
    coordinates: str
    observer: str
    gains: Gains
    theorem_conditions: bool | None
    assessment: object
    loop: object
    options: SimOptions

    @property
    def realizable(self):
        return self.assessment.realizable

    @property
    def status(self):
        """'simulated' (metrics verified), 'unverified' (the independent check disagreed: no
        metrics) or 'refused' (not computable)."""
        if self.assessment.realizable:
            return "simulated"
        return "unverified" if self.assessment.verified is False else "refused"

    @property
    def metrics(self):
        return self.assessment.metrics

    @property
    def label(self):
        if not CONTROLLERS[self.controller].recursion:  # not derived in design coordinates
            return self.controller
        tau = self.loop.design.levelling
        return f"{self.controller} ({self.coordinates}" + (f", levelling {tau:g} s)" if tau is not None else ")")

    def gains_dict(self):
        """Gains the controller uses: c/lambda/epsilon, None for those it does not (backstepping
        uses only c, the other families none), and the parameters of a family outside the
        recursion by name (see :meth:`~dobtune.model.design.Design.gains_dict`)."""
        return self.loop.design.gains_dict(self.gains)

    def as_dict(self):
        """The `dobtune simulate --json` object (a contract: extend, never rename)."""
        a = self.assessment
        d = self.loop.design
        return {
            "controller": self.controller,
            # the design's own (dobc-reference is always derived in its family's coordinates)
            "coordinates": d.coordinates.kind if d.law_states is not None and d.levelling is None
            else self.coordinates,
            "observer": self.observer if d.uses_observer else None,
            "gains": self.gains_dict(),
            "theorem_conditions": self.theorem_conditions,
            "young_counts": list(d.young_counts) if d.young_counts else None,
            "omega": d.coordinates.omega,
            **({"levelling": d.levelling} if d.levelling is not None else {}),
            "realizable": bool(a.realizable),
            "status": self.status,
            "reason": a.reason,
            "diagnostics": a.diagnostics.as_dict(),
            "metrics": a.metrics,
            "check": a.check,
            "settings": {"simulation": self.options.as_dict(), "road": self.loop.road.describe(),
                         "vehicle": self.loop.plant.to_mapping(), "integrator": "cvodes",
                         "dobtune": __version__, "casadi": CASADI_VERSION},
        }


def evaluate(controller="dobc", gains=None, coordinates="physical", *, observer="nominal",
             vehicle=None, road=None, options=None, omega=None, gain_cap=GAIN_CAP, plant=None,
             weighting=None, levelling=None):
    """Derive a controller, judge whether it can be computed, and simulate it if so.

    Parameters
    ----------
    controller : str
        A family of :data:`~dobtune.model.design.CONTROLLERS`.
    gains : Gains or FamilyGains, optional
        Defaults to the paper's (c_i = 40, lambda_j = 200, eps_j = 0.001); a family outside
        the recursion takes its :class:`~dobtune.model.design.FamilyGains` (missing values:
        its defaults; a :class:`Gains` is not its own and gives its defaults).
    coordinates : {'physical', 'scaled'}
    observer : {'nominal', 'printed'}
    vehicle : Vehicle, optional
        Defaults to the published car.
    road : Road, optional
        Defaults to the paper's bump.
    options : SimOptions, optional
    omega : float, optional
        Time scale of scaled coordinates, rad/s.
    gain_cap : float
        Refuse designs whose largest feedback gain exceeds this.
    plant : Vehicle, optional
        The car that is driven, when it differs from the one the law is designed for.
    weighting : {None, 'wk'}
        Append the ISO 2631-1 Wk filter and report ``acc_wk_rms``.
    levelling : float, optional
        Time constant of the levelling law, s (docs/design.md section 7); None: off.

    Returns
    -------
    Evaluation
    """
    vehicle = vehicle or Vehicle()
    gains = gains or Gains()
    options = options or SimOptions()
    loop = build_loop(controller, coordinates, observer, vehicle, road=road, omega=omega, plant=plant,
                      weighting=weighting, parametrised=isinstance(gains, FamilyGains), levelling=levelling)
    a = assess(loop, gains, options, gain_cap=gain_cap, rtol=VERIFY_RTOL, check_options=check_options(options))
    if a.verified is False:
        a.reason = unverified_reason(a.check, options)
    return Evaluation(controller, coordinates, observer, gains, loop.design.theorem_conditions(gains), a,
                      loop, options)


def build_loop(controller, coordinates, observer, vehicle, *, road=None, omega=None, plant=None,
               weighting=None, parametrised=False, levelling=None):
    """The :class:`~dobtune.sim.simulate.ClosedLoop` of a controller derived for ``vehicle`` (what
    :func:`evaluate` simulates and the frequency analysis linearises); ``parametrised``: see
    :class:`~dobtune.model.design.Design`; ``levelling`` (s) or None."""
    design = Design(vehicle, controller, coordinates, omega if coordinates == "scaled" else None,
                    parametrised=parametrised, levelling=levelling)
    return ClosedLoop(design, plant=plant, observer=observer, road=road or Bump(), weighting=weighting)
