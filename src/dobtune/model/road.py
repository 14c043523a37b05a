"""Road profiles: a CasADi expression of time per smooth piece, with the breakpoints between."""
from __future__ import annotations

import collections
import functools
import hashlib
import math
import numbers
import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from dobtune.errors import InputError
from dobtune.fields import param

#: compiled r(t) per road (roads are immutable and hashable), the most recently used first out
#: last: at most :data:`_EVALUATORS_MAX`, so a long sweep over roads cannot grow it without bound
_EVALUATORS = collections.OrderedDict()
_EVALUATORS_MAX = 64
_EVALUATORS_LOCK = threading.Lock()


def _evaluator(key, make):
    """The cached CasADi function of ``key``, built by ``make()`` on a miss (bounded LRU)."""
    with _EVALUATORS_LOCK:
        f = _EVALUATORS.get(key)
        if f is not None:
            _EVALUATORS.move_to_end(key)
            return f
    f = make()
    with _EVALUATORS_LOCK:
        _EVALUATORS[key] = f
        while len(_EVALUATORS) > _EVALUATORS_MAX:
            _EVALUATORS.popitem(last=False)
    return f


class Road:
    """A road height r(t) in m, smooth between its breakpoints.

    Subclasses implement :meth:`piece`, the expression valid on the i-th interval between
    consecutive breakpoints. The simulator integrates piece by piece, so a short event such as a
    bump can never be stepped over by the adaptive integrator.
    """

    #: times (s) where r or one of its derivatives is not smooth, ascending
    breakpoints: tuple = ()

    def max_step(self, i):
        """The longest integrator step allowed on piece i, s (``math.inf`` where r is constant).

        Breakpoints alone do not stop CVODES from stepping over a feature inside a piece (from
        rest on a flat stretch its error estimate is zero and its steps grow without bound, so
        a bump later in the same piece is never evaluated): every piece where r varies bounds
        the step by its shortest feature (a quarter of the shortest period or duration of an
        analytic road, the knot spacing of a table).
        """
        return math.inf

    @property
    def shortest_feature(self):
        """The smallest :meth:`max_step` over the pieces, s (``math.inf`` for a constant road):
        the verification run bounds its step by half of this on every piece."""
        return min((self.max_step(i) for i in range(len(self.breakpoints) + 1)), default=math.inf)

    def piece(self, i, t):
        """Expression of r on interval i (0 is before the first breakpoint)."""
        raise NotImplementedError

    def expression(self, t):
        """r(t) on the whole real line, as one (piecewise) CasADi expression."""
        expr = self.piece(len(self.breakpoints), t)
        for i in reversed(range(len(self.breakpoints))):
            expr = ca.if_else(t < self.breakpoints[i], self.piece(i, t), expr)
        return expr

    def intervals(self, t0, t1):
        """The pieces that meet [t0, t1]: a list of (index, start, end)."""
        edges = [t0] + [b for b in self.breakpoints if t0 < b < t1] + [t1]
        out = []
        for a, b in zip(edges[:-1], edges[1:]):
            i = sum(1 for bp in self.breakpoints if bp <= a)
            out.append((i, a, b))
        return out

    def __call__(self, t):
        """Evaluate r at numeric times (float or array), m."""
        def make():
            ts = ca.SX.sym("t")
            return ca.Function("r", [ts], [self.expression(ts)])

        f = _evaluator(self, make)
        t = np.asarray(t, dtype=float)
        return np.array(f.map(max(t.size, 1))(t.reshape(1, -1))).reshape(t.shape)

    def describe(self):
        """Parameters that define the road, for results."""
        raise NotImplementedError


class _OneEvent(Road):
    """A road flat but for one event on [start, start + span]: the event is one integrator piece,
    its step bounded by a quarter of the span."""

    _span_field = None  # the name of the field holding the event's length, s
    _stays = False  # after the event the road stays at its height (a step), else is back at 0

    def event(self, t):
        """Expression of r during the event (the piece between the breakpoints)."""
        raise NotImplementedError

    def piece(self, i, t):
        if i == 1:
            return self.event(t)
        return _zero(t) + self.height if i == 2 and self._stays else _zero(t)

    def __post_init__(self):
        _finite("height", self.height)
        _finite("start", self.start, minimum=0.0)
        _finite(self._span_field, getattr(self, self._span_field), positive=True)

    @property
    def breakpoints(self):
        return (float(self.start), float(self.start + getattr(self, self._span_field)))

    def max_step(self, i):
        return getattr(self, self._span_field) / 4 if i == 1 else math.inf

    def describe(self):
        return {"type": road_type(self), "height": self.height, "start": self.start,
                self._span_field: getattr(self, self._span_field)}


@dataclass(frozen=True)
class Bump(_OneEvent):
    """The paper's isolated bump: r = h/2*(1 - cos(2*pi*(t - start)/duration)) on [start, start+duration).

    With the defaults (h = 0.05 m, start 0.5 s, duration 0.25 s) this is the paper's
    r = 0.025*(1 - cos(8*pi*t)) for 0.5 <= t < 0.75 s (section 4).

    Parameters
    ----------
    height : float
        Peak height h, m.
    start : float
        Time the wheel reaches the bump, s.
    duration : float
        Time the bump lasts, s.
    """

    height: float = param(0.05, unit="m", doc="bump peak height")
    start: float = param(0.5, unit="s", doc="time the bump starts")
    duration: float = param(0.25, unit="s", doc="bump duration")
    _span_field = "duration"

    def event(self, t):
        w = 2 * math.pi / self.duration
        return 0.5 * self.height * (1 - ca.cos(w * (t - self.start)))


def _finite(name, v, positive=False, minimum=None):
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
        raise InputError(key=f"road.{name}", expected="a finite number", found=repr(v))
    if positive and v <= 0:
        raise InputError(key=f"road.{name}", expected="a positive number", found=repr(v))
    if minimum is not None and v < minimum:
        raise InputError(key=f"road.{name}", expected=f"a number >= {minimum}", found=repr(v))
    return float(v)


def _smoothstep(s):
    """Quintic smoothstep on [0, 1]: C2 joins to 0 and 1 (value, slope and curvature)."""
    return s**3 * (10 - 15 * s + 6 * s**2)


def _zero(t):
    return ca.SX(0) if isinstance(t, ca.SX) else 0 * t


#: ISO 8608 geometric-mean displacement PSD Gd(n0) at n0 = 0.1 cycles/m, m^3, per road class
ISO8608_GD0 = {c: 16e-6 * 4**k for k, c in enumerate("ABCDEFGH")}
ISO8608_N0 = 0.1  # cycles/m


@dataclass(frozen=True)
class ISO8608(Road):
    """A random road of ISO 8608 class A-H driven at a constant speed, deterministic per seed.

    The profile is a sum of sinusoids z(x) = sum_i a_i*cos(2*pi*n_i*x + phi_i) with spatial
    frequencies n_i log-spaced over [n_min, n_max] (cycles/m), phases drawn from a seeded
    generator, and amplitudes a_i = sqrt(2*Gd(n_i)*dn_i) so that its one-sided displacement PSD
    follows Gd(n) = Gd(n0)*(n/n0)^-w with waviness w = 2 and n0 = 0.1 cycles/m. The height is
    faded in over [0, fade] s with a C2 ramp so the car starts at rest on a level road.

    Parameters
    ----------
    road_class : str
        'A' to 'H' (Gd(n0) = 16e-6 * 4^k m^3).
    speed : float
        Vehicle speed, m/s.
    seed : int
        Seed of the phases.
    components : int
        Number of sinusoids.
    n_min, n_max : float
        Spatial frequency band, cycles/m (default 0.011 to 2.83, the standard's range).
    fade : float
        Fade-in time, s.
    """

    road_class: str = param("C", doc="ISO 8608 class", choices=tuple("ABCDEFGH"))
    speed: float = param(20.0, unit="m/s", doc="vehicle speed")
    seed: int = param(0, doc="seed of the phases")
    components: int = param(200, doc="number of sinusoids")
    n_min: float = param(0.011, unit="cycles/m", doc="lowest spatial frequency")
    n_max: float = param(2.83, unit="cycles/m", doc="highest spatial frequency")
    fade: float = param(0.5, unit="s", doc="fade-in time")

    def __post_init__(self):
        if self.road_class not in ISO8608_GD0:
            raise InputError(key="road.road_class", expected="one of A, B, C, D, E, F, G, H",
                             found=repr(self.road_class))
        _finite("speed", self.speed, positive=True)
        _finite("n_min", self.n_min, positive=True)
        _finite("n_max", self.n_max, positive=True)
        _finite("fade", self.fade, positive=True)
        if not self.n_min < self.n_max:
            raise InputError(key="road.n_max", expected=f"more than n_min = {self.n_min}", found=repr(self.n_max))
        for k in ("seed", "components"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < (0 if k == "seed" else 1):
                raise InputError(key=f"road.{k}", expected="a whole number" + (" >= 1" if k == "components" else " >= 0"),
                                 found=repr(v))

    def psd(self, n):
        """Gd(n), m^3 (one-sided displacement PSD in spatial frequency)."""
        return ISO8608_GD0[self.road_class] * (np.asarray(n, dtype=float) / ISO8608_N0) ** -2.0

    def spectrum(self):
        """(n_i cycles/m, a_i m, phi_i rad): the sinusoids of the profile."""
        edges = np.geomspace(self.n_min, self.n_max, self.components + 1)
        n = np.sqrt(edges[:-1] * edges[1:])
        # exact band power: integral of Gd over each band (w = 2)
        power = ISO8608_GD0[self.road_class] * ISO8608_N0**2 * (1 / edges[:-1] - 1 / edges[1:])
        amp = np.sqrt(2 * power)
        phase = np.random.default_rng(self.seed).uniform(0.0, 2 * np.pi, self.components)
        return n, amp, phase

    def profile(self, x):
        """z(x) in m at distances x (m), numpy, without the fade-in."""
        n, a, ph = self.spectrum()
        x = np.asarray(x, dtype=float)
        return np.cos(2 * np.pi * np.multiply.outer(x, n) + ph) @ a

    @property
    def breakpoints(self):
        return (float(self.fade),)

    def max_step(self, i):
        # a quarter period of the fastest sinusoid, in the fade-in too
        return 1.0 / (4 * self.n_max * self.speed)

    def _sum(self, t):
        n, a, ph = self.spectrum()
        w = 2 * np.pi * n * self.speed
        return sum(float(ai) * ca.cos(float(wi) * t + float(pi)) for ai, wi, pi in zip(a, w, ph))

    def piece(self, i, t):
        z = self._sum(t)
        return z * _smoothstep(t / self.fade) if i == 0 else z

    def describe(self):
        return {"type": "iso8608", "road_class": self.road_class, "speed": self.speed, "seed": self.seed,
                "components": self.components, "n_min": self.n_min, "n_max": self.n_max, "fade": self.fade}


@dataclass(frozen=True)
class SmoothStep(_OneEvent):
    """A step of ``height`` m rising over ``rise`` s from ``start`` s with a C2 quintic."""

    height: float = param(0.05, unit="m", doc="step height")
    start: float = param(0.5, unit="s", doc="time the step starts")
    rise: float = param(0.05, unit="s", doc="rise time (C2 quintic)")
    _span_field = "rise"
    _stays = True

    def event(self, t):
        return self.height * _smoothstep((t - self.start) / self.rise)


@dataclass(frozen=True)
class SineSweep(Road):
    """A linear chirp of amplitude ``amplitude`` m from f_start to f_end Hz over ``duration`` s,
    from ``start`` s, with C2 amplitude ramps over the first and last ``ramp`` fraction."""

    amplitude: float = param(0.01, unit="m", doc="amplitude")
    f_start: float = param(0.5, unit="Hz", doc="start frequency")
    f_end: float = param(20.0, unit="Hz", doc="end frequency")
    start: float = param(0.0, unit="s", doc="start time")
    duration: float = param(10.0, unit="s", doc="sweep duration")
    ramp: float = param(0.1, doc="fraction of the duration ramped in and out")

    def __post_init__(self):
        _finite("amplitude", self.amplitude)
        _finite("f_start", self.f_start, positive=True)
        _finite("f_end", self.f_end, positive=True)
        _finite("start", self.start, minimum=0.0)
        _finite("duration", self.duration, positive=True)
        if not (isinstance(self.ramp, numbers.Real) and 0 < self.ramp <= 0.5):
            raise InputError(key="road.ramp", expected="a fraction in (0, 0.5]", found=repr(self.ramp))

    @property
    def breakpoints(self):
        tr = self.ramp * self.duration
        a, b = self.start, self.start + self.duration
        return tuple(sorted({float(a), float(a + tr), float(b - tr), float(b)}))

    def max_step(self, i):
        # a quarter period at the highest frequency, on the ramps too
        inside = 0 < i < len(self.breakpoints)
        return 1.0 / (4 * max(self.f_start, self.f_end)) if inside else math.inf

    def _chirp(self, t):
        tau = t - self.start
        k = (self.f_end - self.f_start) / self.duration
        return self.amplitude * ca.sin(2 * math.pi * (self.f_start * tau + 0.5 * k * tau**2))

    def piece(self, i, t):
        bps = self.breakpoints
        n = len(bps)
        if i == 0 or i >= n:
            return _zero(t)
        tr = self.ramp * self.duration
        if i == 1:  # ramp in (with ramp = 0.5 the ramps meet and there is no middle piece)
            return self._chirp(t) * _smoothstep((t - self.start) / tr)
        if i == n - 1:
            return self._chirp(t) * _smoothstep((self.start + self.duration - t) / tr)
        return self._chirp(t)

    def describe(self):
        return {"type": "sine_sweep", "amplitude": self.amplitude, "f_start": self.f_start,
                "f_end": self.f_end, "start": self.start, "duration": self.duration, "ramp": self.ramp}


#: a table's knot intervals are grouped into integrator pieces of spacings within this ratio
TABLE_SPACING_RATIO = 2.0
#: more groups than this and the table is one piece bounded by its smallest spacing (every
#: piece costs an integrator to build)
TABLE_MAX_PIECES = 32


def _spacing_groups(times):
    """Knot indices where a table's pieces start and end, and each piece's smallest spacing:
    ([0, k1, ..., n-1], [h_0, h_1, ...]); consecutive knot intervals whose spacings stay within
    :data:`TABLE_SPACING_RATIO` of each other share a piece."""
    d = np.diff(np.asarray(times, dtype=float))
    cuts, mins = [0], []
    lo = hi = d[0]
    for k in range(1, d.size):
        a, b = min(lo, d[k]), max(hi, d[k])
        if b > TABLE_SPACING_RATIO * a:
            cuts.append(k)
            mins.append(float(lo))
            lo = hi = d[k]
        else:
            lo, hi = a, b
    cuts.append(d.size)
    mins.append(float(lo))
    if len(mins) > TABLE_MAX_PIECES:
        return [0, d.size], [float(d.min())]
    return cuts, mins


@dataclass(frozen=True)
class TableRoad(Road):
    """A measured profile: heights at times (s), interpolated by a cubic B-spline (C2).

    Outside the table the height is held at its first and last value. Build it from a CSV file
    with :func:`read_road_csv`. The integrator's step never exceeds the knot spacing (the
    shortest feature a table can describe): the knot intervals are grouped into pieces of
    similar spacing (within :data:`TABLE_SPACING_RATIO`), each bounded by its smallest one, so
    a flat stretch followed by a bump is never stepped over and a dense table costs no piece
    per knot.

    ``sha256`` is the digest of the file's bytes it was read from (empty when built in code).
    """

    times: tuple = param((0.0, 1.0), unit="s", doc="abscissa of the knots, strictly increasing")
    heights: tuple = param((0.0, 0.0), unit="m", doc="road height at each knot")
    source: str = param("", doc="file the table was read from")
    sha256: str = param("", doc="sha256 of the file's bytes")

    def __post_init__(self):
        t = np.asarray(self.times, dtype=float)
        z = np.asarray(self.heights, dtype=float)
        where = self.source or "road table"
        if t.ndim != 1 or t.size < 4 or t.size != z.size:
            raise InputError(source=where, expected="at least 4 (abscissa, height) rows", found=f"{t.size} rows")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(z))):
            bad = int(np.nonzero(~(np.isfinite(t) & np.isfinite(z)))[0][0])
            raise InputError(source=where, key=f"row {bad + 2}", expected="finite numbers", found="nan or inf")
        if np.any(np.diff(t) <= 0):
            bad = int(np.nonzero(np.diff(t) <= 0)[0][0])
            raise InputError(source=where, key=f"row {bad + 3}", expected="a strictly increasing abscissa",
                             found=f"{float(t[bad + 1]):g} after {float(t[bad]):g}")

    @functools.cached_property
    def _groups(self):
        return _spacing_groups(self.times)

    @property
    def breakpoints(self):
        return tuple(float(self.times[k]) for k in self._groups[0])

    @property
    def shortest_feature(self):
        # straight from the knots, not from the pieces' bounds: the verification run must not
        # share a mistake in the grouping
        return float(np.min(np.diff(np.asarray(self.times, dtype=float))))

    def max_step(self, i):
        mins = self._groups[1]
        return mins[i - 1] if 1 <= i <= len(mins) else math.inf

    def _spline(self):
        return _evaluator(("spline", self), lambda: ca.interpolant(
            "road", "bspline", [list(map(float, self.times))], list(map(float, self.heights))))

    def piece(self, i, t):
        if i == 0:
            return _zero(t) + float(self.heights[0])
        if i == len(self.breakpoints):
            return _zero(t) + float(self.heights[-1])
        return self._spline()(t)

    def describe(self):
        return {"type": "csv", "source": self.source, "sha256": self.sha256, "rows": len(self.times),
                "t_start": float(self.times[0]), "t_end": float(self.times[-1])}


def read_road_csv(path, speed=None):
    """A :class:`TableRoad` from a CSV file with a header naming the units.

    The header must be ``time_s,height_m`` or ``distance_m,height_m``; a distance column
    needs ``speed`` (m/s) to become time. The road records the sha256 of the bytes it read.
    """
    import csv
    import io

    p = str(path)
    try:
        with open(p, "rb") as fh:
            data = fh.read()
    except OSError as err:
        raise InputError(f"cannot be read ({err.strerror})", source=p) from None
    try:
        rows = list(csv.reader(io.StringIO(data.decode("utf-8"), newline="")))
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", source=p, expected="a CSV file") from None
    if not rows:
        raise InputError("the file is empty", source=p, expected="a header time_s,height_m")
    head = [h.strip().lower() for h in rows[0]]
    if head not in (["time_s", "height_m"], ["distance_m", "height_m"]):
        raise InputError(source=p, key="header", expected="time_s,height_m or distance_m,height_m",
                         found=",".join(rows[0]))
    xs, zs, lines, raw = [], [], [], []
    for k, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 2:
            raise InputError(source=p, key=f"row {k}", expected="2 columns", found=f"{len(row)}")
        try:
            x, z = float(row[0]), float(row[1])
        except ValueError:
            raise InputError(source=p, key=f"row {k}", expected="numbers", found=repr(",".join(row))) from None
        if not (math.isfinite(x) and math.isfinite(z)):
            raise InputError(source=p, key=f"row {k}", expected="finite numbers", found=repr(",".join(row)))
        if xs and x <= xs[-1]:
            raise InputError(source=p, key=f"row {k}", expected="a strictly increasing abscissa",
                             found=f"{row[0].strip()} after {raw[-1]}")
        xs.append(x)
        zs.append(z)
        lines.append(k)
        raw.append(row[0].strip())
    if head[0] == "distance_m":
        if speed is None or not speed > 0:
            raise InputError(source=p, key="speed", expected="a positive speed in m/s for a distance column",
                             found=repr(speed))
        xs = [x / speed for x in xs]
    return TableRoad(tuple(xs), tuple(zs), p, hashlib.sha256(data).hexdigest())


#: the road types by the name a study file and ``--road`` use (``describe()["type"]``): adding a
#: road type is one class in this module and one line here
ROADS = {
    "bump": Bump,
    "iso8608": ISO8608,
    "step": SmoothStep,
    "sine_sweep": SineSweep,
    "csv": TableRoad,
}


def road_type(road):
    """The registry name of ``road`` (its class's key in :data:`ROADS`)."""
    for name, cls in ROADS.items():
        if type(road) is cls:
            return name
    raise KeyError(f"{type(road).__name__} is not in dobtune.model.road.ROADS")
