"""What is tuned: the problem (controller, car, road, limits, objective), apart from how it is solved.

Imports the base, model and sim layers only.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, asdict, replace

import numpy as np

from dobtune.errors import InputError
from dobtune.fields import param
from dobtune.model.design import CONTROLLERS, RECURSION_PARAMETERS, TUNABLE, check_levelling
from dobtune.model.road import Bump
from dobtune.model.vehicle import Vehicle
from dobtune.sim.metrics import GAIN_CAP
from dobtune.sim.simulate import SimOptions

#: default bounds of each gain of the recursion (c_i and lambda_j in 1/s, eps_j dimensionless); every
#: family's own are in its registry entry (:class:`~dobtune.model.design.Parameter`)
DEFAULT_BOUNDS = {p.name: p.bounds for p in RECURSION_PARAMETERS}
#: the theorem's strict inequality lambda_j/omega > n_j*eps_j is imposed with this margin (in log)
THEOREM_MARGIN = 1e-3
#: the decay-rate rows require poles left of -(1 + DECAY_MARGIN) sigma: at the usual optimum several
#: poles meet at the shift, where a row's tolerance moves them by about its k-th root (k poles):
#: with BACKOFF (0.1%) IPOPT's solutions had poles 0.3-0.4% right of the shift at sigma = 150-250
DECAY_MARGIN = 1e-2
#: terms of a weighted objective and what each is normalised by
OBJECTIVE_TERMS = ("acc_rms", "susp_travel_rms", "tire_load_rms", "force_rms", "acc_wk_rms")


def gains_used(controller):
    """Names of the gains a controller depends on."""
    return CONTROLLERS[controller].gains


@dataclass(frozen=True)
class Limits:
    """Limits over the whole horizon.

    Attributes
    ----------
    travel : float
        |suspension travel| bound, m (default 0.08).
    force : float
        |u| bound, N (default 2500).
    tire_load : bool
        Also bound |dynamic tire load| by the static load (Mb+Mus)*g.
    tire_load_rms : float or None
        Requirement: RMS of the dynamic tire load Kt*(xw - r) over the horizon <= this, N, on
        every scenario (stationary problems: the stationary RMS). None: off.
    travel_rms : float or None
        Requirement: RMS of the suspension travel xs - xw over the horizon <= this, m, on every
        scenario (stationary problems: the stationary RMS, as ``bound --causal
        --travel-rms-limit``). None: off.
    tire_contact : bool
        Requirement: Kt*(xw - r) <= (Mb+Mus)*g at every grid point: the contact force
        (Mb+Mus)*g - Kt*(xw - r) stays >= 0, the tire never lifts off (the lift-off side of
        ``tire_load``, :data:`~dobtune.model.vehicle.LIFT_OFF_SIDE`).
    decay_rate : float or None
        Requirement: every pole of the closed loop (plant, observer and the law's own states:
        levelling's r_lp, a pole at -1/tau whatever the gains) has real part <= -this, 1/s. None: off.
    rest_at_end : float or None
        Requirement: at T the car is at rest on the road, every component of
        (xs - r, xw - r, xs', xw') within this fraction of the passive car's peak of the same
        component on the same scenario (see :func:`dobtune.tune.requirements.end_state`). None: off.
    """

    travel: float = param(0.08, unit="m", doc="|suspension travel| bound over the horizon")
    force: float = param(2500.0, unit="N", doc="|u| bound over the horizon")
    tire_load: bool = param(False, doc="also bound |dynamic tire load| by the static load (Mb+Mus)*g")
    tire_load_rms: float | None = param(None, unit="N", doc="dynamic tire-load RMS limit on every scenario "
                                                           "(none by default)")
    tire_contact: bool = param(False, doc="keep Kt*(xw - r) <= (Mb+Mus)*g: the contact force stays >= 0, "
                                           "the tire never lifts off")
    decay_rate: float | None = param(None, unit="1/s", doc="closed-loop decay rate: every pole's real part "
                                                          "<= -decay_rate (none by default)")
    rest_at_end: float | None = param(None, doc="at T every component of (xs - r, xw - r, xs', xw') within this "
                                                "fraction of the passive car's peak (none by default)")
    travel_rms: float | None = param(None, unit="m", doc="suspension-travel RMS limit on every scenario (none by "
                                                        "default)")

    def __post_init__(self):
        for k in ("travel", "force", "tire_load_rms", "decay_rate", "rest_at_end", "travel_rms"):
            v = getattr(self, k)
            if v is None and k not in ("travel", "force"):
                continue
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
                raise InputError(key=k, expected="a positive number", found=repr(v))
        for k in ("tire_load", "tire_contact"):
            if not isinstance(getattr(self, k), bool):
                raise InputError(key=k, expected="true or false", found=repr(getattr(self, k)))

    def requirements(self):
        """The active requirements (the limits beyond travel and force): {name: value}."""
        return {k: v for k, v in asdict(self).items() if k in REQUIREMENTS and v not in (None, False)}

    def describe(self):
        """The limits as a mapping; the requirements only when active (so a problem without any
        is described exactly as before they existed)."""
        d = asdict(self)
        return {k: v for k, v in d.items() if k not in REQUIREMENTS or v not in (None, False)}


#: the default tolerance of rest at the end (``--rest-at-end`` without a value): 5% of the passive peak
REST_TOLERANCE = 0.05
#: the road-holding and settling requirements of :class:`Limits` (each off by default)
REQUIREMENTS = ("tire_load_rms", "tire_contact", "decay_rate", "rest_at_end", "travel_rms")


@dataclass(frozen=True)
class Scenario:
    """One case of a robust tuning: the car that is driven (the design stays nominal) and a road.

    Attributes
    ----------
    stationary : bool
        The scenario is judged by its exact stationary metrics on the road's PSD (an iso8608
        road): its objective terms and RMS limits are stationary values (see
        :meth:`TuningProblem.scenario_limits` for what a stationary scenario imposes beside
        time-domain ones).
    weights : tuple of (term, weight)
        The scenario's own objective (empty: the problem's), e.g. ``acc_wk_rms`` on a random
        road beside ``acc_rms`` on the bump.
    """

    name: str
    vehicle: Vehicle
    road: object
    stationary: bool = False
    weights: tuple = ()

    def describe(self):
        # a scenario without the options is described exactly as before they existed
        return {"name": self.name, "vehicle": self.vehicle.to_mapping(), "road": self.road.describe(),
                **({"stationary": True} if self.stationary else {}),
                **({"objective": dict(self.weights)} if self.weights else {})}


@dataclass(frozen=True)
class TuningProblem:
    """What is tuned, against what, under which limits. Solver settings live elsewhere.

    Attributes
    ----------
    controller : str
        A tunable family of :data:`~dobtune.model.design.CONTROLLERS`.
    coordinates : {'scaled', 'physical'}
    vehicle : Vehicle
    road : Road
    options : SimOptions
    observer : {'nominal', 'printed'}
    omega : float or None
    levelling : float or None
        Time constant of the levelling law, s (docs/design.md section 7); None: off.
    fixed : tuple of (name, value)
        Gains held at a value (not tuned).
    bounds : tuple of (name, (low, high))
        Overrides of :data:`DEFAULT_BOUNDS`.
    limits : Limits
    weights : tuple of (term, weight)
        Objective: sum of weight * (term / normaliser), normalisers the passive car's value
        (force_rms: the force limit). Default: acc_rms alone.
    theorem : bool
        Impose lambda_j > n_j*eps_j (scaled: lambda_j/omega).
    gain_cap : float
        Every design must keep max |K| below this (so it stays computable).
    """

    controller: str = param("dobc", choices=TUNABLE, doc="the controller family tuned")
    coordinates: str = param("scaled", choices=("scaled", "physical"), doc="coordinates the law is derived in")
    vehicle: Vehicle = field(default_factory=Vehicle)
    road: object = field(default_factory=Bump)
    options: SimOptions = field(default_factory=SimOptions)
    observer: str = param("nominal", choices=("nominal", "printed"), doc="observer form (dobc only)")
    omega: float | None = param(None, unit="rad/s", doc="time scale of scaled coordinates (None: the car's)")
    levelling: float | None = param(None, unit="s", doc="levelling time constant of the law (None: off)")
    fixed: tuple = param((), doc="gains held at a value, (name, value) pairs")
    bounds: tuple = param((), doc="overrides of the default search box, (name, (low, high)) pairs")
    limits: Limits = field(default_factory=Limits)
    weights: tuple = param((("acc_rms", 1.0),), doc="objective: (term, weight) pairs, each term normalised "
                                                      "by the passive car's value (force_rms: the force limit)")
    theorem: bool = param(True, doc="impose the theorem's conditions lambda_j > n_j*eps_j (scaled: lambda_j/omega)")
    gain_cap: float = param(GAIN_CAP, doc="every design keeps its largest feedback gain max |K| below this")
    scenarios: tuple = ()
    aggregate: str = param("mean", choices=("mean", "max"), doc="how a robust objective combines the scenarios")
    warm_start: str | None = param(None, doc="scenario tuned alone first, its design a start of the full problem")
    stationary: bool = param(False, doc="the objective's RMS terms (and the tire-load RMS limit) are the exact "
                                        "stationary values on the road's PSD (iso8608 roads only)")

    def __post_init__(self):
        if self.aggregate not in ("mean", "max"):
            raise InputError(key="aggregate", expected="mean | max", found=repr(self.aggregate))
        names = [sc.name for sc in self.scenarios]
        if len(set(names)) != len(names):
            raise InputError(key="scenarios", expected="unique scenario names", found=repr(names))
        if self.warm_start is not None and self.warm_start not in names:
            raise InputError(key="warm_start", expected="one of the scenarios: " + ", ".join(names),
                             found=repr(self.warm_start))
        if self.controller not in TUNABLE:
            raise InputError(key="controller", expected=" | ".join(TUNABLE), found=repr(self.controller))
        object.__setattr__(self, "levelling", check_levelling(self.levelling, self.controller))
        if self.levelling is not None and self.limits.decay_rate is not None:
            # r_lp' = (d_hat1 - r_lp)/tau is driven by the observer's error alone: -1/tau is a pole
            # of the levelled loop whatever the gains (docs/design.md section 7)
            if self.limits.decay_rate * (1 + DECAY_MARGIN) >= 1 / self.levelling:
                raise InputError("the levelling filter's pole -1/tau is a pole of the loop whatever the gains",
                                 key="decay_rate", expected=f"a decay rate below 1/tau/(1 + {DECAY_MARGIN:g}) = "
                                 f"{1 / self.levelling / (1 + DECAY_MARGIN):.4g} 1/s (levelling {self.levelling:g} s)",
                                 found=repr(self.limits.decay_rate))
        family = CONTROLLERS[self.controller]
        used = gains_used(self.controller)
        for name, value in self.fixed:
            if name not in family.names:
                raise InputError(key="fix", expected="one of " + ", ".join(family.names), found=repr(name))
            if name not in used:
                raise InputError(f"{self.controller} does not use {name}", key="fix")
            family.parameter(name).check_value(value, f"fix {name}")
            if math.isinf(value) and self.theorem:
                raise InputError(f"{name}=inf cannot meet the theorem's conditions "
                                 "lambda_j > n_j*eps_j; turn the theorem off", key=f"fix {name}")
        for name, (lo, hi) in self.bounds:
            if name not in family.names:
                raise InputError(key="bounds", expected="one of " + ", ".join(family.names), found=repr(name))
            family.parameter(name).check_bounds(lo, hi, f"bounds {name}")
        for weights in [self.weights] + [sc.weights for sc in self.scenarios if sc.weights]:
            _check_weights(weights)
        if not self.free:
            raise InputError(key="fix", expected="at least one gain left free", found="all fixed")
        for sc in self.scenario_list():
            if self.is_stationary(sc) and sc.road.describe().get("type") != "iso8608":
                raise InputError(key="stationary", expected="iso8608 roads on every stationary scenario",
                                 found=repr(sc.road.describe().get("type")))

    def scenario_list(self):
        """The scenarios tuned over; without any, the single (vehicle, road) of the problem."""
        return list(self.scenarios) or [Scenario("nominal", self.vehicle, self.road)]

    def is_stationary(self, scenario):
        """Whether ``scenario`` is judged by its stationary metrics (the problem's ``stationary``,
        or the scenario's own)."""
        return self.stationary or scenario.stationary

    @property
    def mixed(self):
        """Stationary scenarios beside time-domain ones (e.g. the bump and an ISO road)."""
        kinds = {self.is_stationary(sc) for sc in self.scenario_list()}
        return len(kinds) == 2

    @property
    def any_stationary(self):
        return any(self.is_stationary(sc) for sc in self.scenario_list())

    def weights_at(self, scenario):
        """The objective (term, weight) pairs of ``scenario``: its own, else the problem's."""
        return scenario.weights or self.weights

    def time_rows(self, scenario):
        """Whether ``scenario`` imposes time-domain rows (peaks, tire contact, rest at the end)
        on a simulated road: every scenario but the stationary ones of a mixed problem, whose
        time-domain limits are the time-domain scenarios' (a stationary problem alone keeps them,
        on the simulated road sample or, through an implementation, on the paper's bump)."""
        return not (self.mixed and self.is_stationary(scenario))

    def scenario_limits(self, scenario):
        """The :class:`Limits` imposed on ``scenario``. In a mixed problem the RMS limits
        (tire load, travel) hold on its stationary scenarios only, where they are the stationary
        RMS of the random road, and the time-domain requirements (tire contact, the tire-load
        peak, rest at the end) on its time-domain scenarios only; the decay rate on every one.
        Otherwise every limit on every scenario."""
        if not self.mixed:
            return self.limits
        if self.is_stationary(scenario):
            return replace(self.limits, tire_load=False, tire_contact=False, rest_at_end=None)
        return replace(self.limits, tire_load_rms=None, travel_rms=None)

    @property
    def free(self):
        fixed = dict(self.fixed)
        return tuple(n for n in gains_used(self.controller) if n not in fixed)

    @property
    def family(self):
        """The :class:`~dobtune.model.design.ControllerFamily` tuned."""
        return CONTROLLERS[self.controller]

    def bound(self, name):
        """The search box of a parameter: the override, else the family's default for the car."""
        given = dict(self.bounds).get(name)
        return given if given is not None else self.family.parameter(name).default_bounds(self.vehicle)

    def defaults(self):
        """The family's full parameter vector at its defaults for the car (the recursion: the
        paper's gains), unused gains at their unused value."""
        v = self.family.defaults(self.vehicle)
        return np.array([v[n] for n in self.family.names], dtype=float)

    def base_vector(self):
        """The full gain vector with fixed values (free ones at their default: the paper's value
        for the recursion)."""
        v = dict(zip(self.family.names, self.defaults()))
        v.update(dict(self.fixed))
        return np.array([v[n] for n in self.family.names], dtype=float)

    def describe(self):
        return {"controller": self.controller, "coordinates": self.coordinates,
                "observer": self.observer, "omega": self.omega,
                **({"levelling": self.levelling} if self.levelling is not None else {}),
                "vehicle": self.vehicle.to_mapping(), "road": self.road.describe(),
                "simulation": self.options.as_dict(), "fixed": dict(self.fixed),
                "bounds": {n: list(self.bound(n)) for n in self.free},
                "limits": self.limits.describe(), "objective": dict(self.weights),
                "theorem": self.theorem, "gain_cap": self.gain_cap,
                "scenarios": [sc.describe() for sc in self.scenarios], "aggregate": self.aggregate,
                **({"stationary": True} if self.stationary else {})}


def _check_weights(weights):
    """An objective's (term, weight) pairs: known terms, weights >= 0, one positive."""
    for term, w in weights:
        if term not in OBJECTIVE_TERMS:
            raise InputError(key="objective", expected=" | ".join(OBJECTIVE_TERMS), found=repr(term))
        if not (isinstance(w, numbers.Real) and w >= 0 and math.isfinite(w)):
            raise InputError(key=f"objective {term}", expected="a weight >= 0", found=repr(w))
    if not any(w > 0 for _, w in weights):
        raise InputError(key="objective", expected="at least one positive weight", found="none")


def _scenario_objective(problem, metrics, traj, norm, weights=None):
    T = problem.options.t_end
    rms = dict(metrics)
    rms["susp_travel_rms"] = math.sqrt(traj.integrals["travel"] / T)
    return sum(w * rms[t] / norm[t] for t, w in (weights or problem.weights) if w > 0)


def scenario_objective(problem, traj, passive_traj):
    """The per-scenario objective of ``problem`` for a trajectory, normalised by the passive car's
    trajectory on the same scenario (as the NLP does); force_rms is normalised by the limit."""
    from dobtune.sim.metrics import compute_metrics

    T = problem.options.t_end
    m, pm = compute_metrics(traj), compute_metrics(passive_traj)
    m["susp_travel_rms"] = math.sqrt(traj.integrals["travel"] / T)
    pm["susp_travel_rms"] = math.sqrt(passive_traj.integrals["travel"] / T)
    pm["force_rms"] = problem.limits.force
    return sum(w * m[t] / pm[t] for t, w in problem.weights if w > 0)
