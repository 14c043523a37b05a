"""What the commands share: exit codes, the argument parser, value converters, option groups whose
defaults and help come from the core's dataclass fields, and the one table of core field names
to option names."""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import os
import re

from dobtune import fields
from dobtune.errors import InputError, did_you_mean

EXIT_OK, EXIT_INPUT, EXIT_REFUSED, EXIT_INFEASIBLE, EXIT_FAILED = 0, 2, 3, 4, 5
EXIT_UNCONVERGED, EXIT_INCOMPLETE = 6, 7


VEHICLE_HELP = ("vehicle YAML file, or paper (default: the published car, configs/vehicles/paper.yaml, "
                "packaged: found from any directory)")

ROAD_HELP = ("road TYPE,KEY=VALUE,... with the study format's keys, e.g. iso8608,road_class=C,speed=20 "
             "(default: the paper's bump)")


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line, exit 2."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # '-1,200' is a (bad) value, not an option: let the converters say what is wrong with it
        self._negative_number_matcher = re.compile(r"^-\d|^-\.\d|^-inf")

    def _check_value(self, action, value):
        # argparse's own check, with the closest choice suggested (e.g. --controller dobcc)
        if action.choices is not None and value not in action.choices:
            choices = ", ".join(map(repr, action.choices))
            raise argparse.ArgumentError(action, f"invalid choice: {value!r}"
                                         f"{did_you_mean(value, action.choices)} (choose from {choices})")

    def error(self, message):
        sub = self.prog.split(" ", 1)[1] if " " in self.prog else ""  # 'dobtune tune' -> 'tune'
        raise InputError(f"{sub}: {message}" if sub else message)


def _numbers(text, n, option, allow_inf=False):
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != n:
        raise InputError(key=option, expected=f"{n} comma-separated numbers", found=repr(text))
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise InputError(key=option, expected="numbers" + (" or inf" if allow_inf else ""),
                             found=repr(p)) from None
        if math.isnan(v) or v <= 0 or (math.isinf(v) and not allow_inf):
            what = "positive numbers or inf" if allow_inf else "positive finite numbers"
            raise InputError(key=option, expected=what, found=repr(p))
        out.append(v)
    return tuple(out)


def positive(option):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            v = None
        if v is None or not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"expected a positive number; found {text!r}")
        return v
    return conv


def parse_levelling(text):
    """--levelling: a time constant in s, or ``off``."""
    if str(text).strip().lower() == "off":
        return None
    return positive("--levelling")(text)


LEVELLING_HELP = ("levelling time constant TAU, s, or off (default): the law regulates y1 to its static value "
                  "on a low-passed road estimate, keeping the suspension near static on a step or grade (dobc)")


def levelling_for(name, levelling):
    """The levelling of controller ``name`` under ``--levelling``: it applies to the laws with the
    disturbance observer (the others are simulated as they are)."""
    from dobtune.model.design import CONTROLLERS

    return levelling if CONTROLLERS[name].uses_observer else None


def count(option, lo):
    def conv(text):
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or v < lo:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {lo}; found {text!r}")
        return v
    return conv


def _scalar(text):
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def _writable_folder(option, path):
    """Create ``path`` if needed; a path that cannot be a writable folder is bad input."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as err:
        raise InputError(key=option, expected="a folder that can be created and written",
                         found=f"{path!r} ({err.strerror})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(key=option, expected="a writable folder", found=f"{path!r} (permission denied)")


def _folders_or_nothing(option, paths):
    """Each path is a folder or does not exist yet (checked before anything is written)."""
    for path in paths:
        if os.path.exists(path) and not os.path.isdir(path):
            raise InputError(key=option, expected=f"a folder (or nothing) at {path!r}", found="a file")


def _json_default(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return str(v)


#: core field (the key of a core InputError) -> the option that sets it; the one place a core
#: name becomes a CLI name, so the core's errors never name options and the CLI's always do
OPTION_NAMES = {
    "t_end": "--t-end", "dt": "--dt", "reltol": "--reltol", "abstol": "--abstol",
    "controller": "--controller", "coordinates": "--coordinates", "omega": "--omega",
    "observer": "--observer", "vehicle": "--vehicle", "road": "--road",
    "c": "--c", "lambda": "--lambda", "epsilon": "--epsilon",
    "travel": "--travel-limit", "force": "--force-limit", "tire_load": "--tire-load-limit",
    "tire_load_rms": "--tire-load-rms-limit", "tire_contact": "--tire-contact", "travel_rms": "--travel-rms-limit",
    "decay_rate": "--decay-rate", "rest_at_end": "--rest-at-end", "stationary": "--stationary",
    "objective": "--objective",
    "fix": "--fix", "bounds": "--bound", "theorem": "--no-theorem", "gain_cap": "--gain-cap",
    "starts": "--starts", "seed": "--seed", "jobs": "--jobs", "max_iter": "--max-iter",
    "max_seconds": "--max-seconds", "constraints": "--constraints",
    "implementation": "--implementation", "scheduler": "--scheduler", "levelling": "--levelling",
}


@contextlib.contextmanager
def core_names():
    """Inside: a core InputError about a field set from an option (no source, key a field of
    :data:`OPTION_NAMES`, e.g. ``fix c9``) is raised again naming the option (``--fix c9``)."""
    try:
        yield
    except InputError as err:
        field, _, rest = str(err.key or "").partition(" ")
        option = OPTION_NAMES.get(field)
        if err.source is not None or option is None:
            raise
        raise InputError(err.detail, key=f"{option} {rest}" if rest else option,
                         expected=err.expected, found=err.found) from None


def field_default(cls, name):
    """The default of field ``name`` of dataclass ``cls`` (the one place it is written)."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            break
    raise KeyError(f"{cls.__name__}.{name} has no default")


def from_field(cls, name, help=None, **kwargs):
    """argparse keywords of an option that sets field ``name`` of ``cls``: its default, its
    choices and its help from the field's metadata (:mod:`dobtune.fields`); ``help`` (formatted
    with ``default``) where the field has none yet, ``argparse.SUPPRESS`` to hide the option."""
    try:
        spec = fields.spec(cls, name)
    except KeyError:
        spec = None
    value = spec.default if spec is not None else field_default(cls, name)
    out = {"default": value}
    if spec is not None and spec.choices and "type" not in kwargs:
        out["choices"] = list(spec.choices)
    if help is argparse.SUPPRESS:
        out["help"] = help
    elif spec is not None:
        out["help"] = spec.help()
    elif help is not None:
        out["help"] = help.format(default=value)
    out.update(kwargs)
    return out


def add_sim_options(parser, tolerances=True):
    """--t-end, --dt, --reltol, --abstol: a :class:`~dobtune.sim.simulate.SimOptions`
    (``tolerances=False`` hides the tolerances from the help)."""
    from dobtune.sim.simulate import SimOptions

    hidden = None if tolerances else argparse.SUPPRESS
    for name, text in (("t_end", "horizon T, s (default {default:g})"),
                       ("dt", "output grid step, s (default {default:g})"),
                       ("reltol", hidden or "CVODES reltol ({default:g})"),
                       ("abstol", hidden or "CVODES abstol ({default:g})")):
        option = OPTION_NAMES[name]
        parser.add_argument(option, **from_field(SimOptions, name, text, type=positive(option)))


def check_grid(t_end, dt):
    """Refuse a horizon and step with more output samples than a study may ask for (the study
    files' guard, :data:`dobtune.study.sweeps.MAX_SAMPLES`), before any work."""
    from dobtune.study.sweeps import MAX_SAMPLES, samples

    n = samples(t_end, dt)
    if n > MAX_SAMPLES:
        raise InputError(key="--dt", expected=f"at most {MAX_SAMPLES} output samples per signal "
                         "(--t-end/--dt + 1; a larger --dt or a shorter --t-end)", found=f"{n:.4g} samples")


def sim_options(args):
    """The :class:`~dobtune.sim.simulate.SimOptions` of :func:`add_sim_options`."""
    from dobtune.sim.simulate import SimOptions

    check_grid(args.t_end, args.dt)
    with core_names():
        return SimOptions(t_end=args.t_end, dt=args.dt, reltol=args.reltol, abstol=args.abstol)


def _gains(args, names):
    """{controller: its gains} from --c/--lambda/--epsilon (the recursion's :class:`Gains`) and
    --gain NAME=VALUE (the other families' :class:`FamilyGains`); --omega checked against
    --coordinates. An option no named controller uses is an error."""
    from dobtune import PAPER_GAINS
    from dobtune.model.design import CONTROLLERS, Gains

    families = [CONTROLLERS[n] for n in names]
    recursion = [f for f in families if f.recursion]
    paper = Gains(_numbers(args.c, 4, "--c") if args.c is not None else PAPER_GAINS[:4],
                  _numbers(args.lam, 2, "--lambda") if args.lam is not None else PAPER_GAINS[4:6],
                  _numbers(args.epsilon, 2, "--epsilon", allow_inf=True) if args.epsilon is not None
                  else PAPER_GAINS[6:8])
    given = [o for o, v in (("--c", args.c), ("--lambda", args.lam), ("--epsilon", args.epsilon)) if v is not None]
    if given and not recursion and any(n != "passive" for n in names):  # passive ignores them, as always
        raise InputError(f"{', '.join(names)} take no {given[0]} (c, lambda and epsilon are the "
                         "recursion's gains)", key=given[0],
                         expected="--gain NAME=VALUE with the family's gain names", found=given[0])
    if args.omega is not None and args.coordinates != "scaled":
        raise InputError(key="--omega", expected="--coordinates scaled (omega is its time scale)",
                         found=f"--coordinates {args.coordinates}")
    values = {}
    for item in getattr(args, "gain", None) or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        known = sorted({g for f in families if not f.recursion for g in f.names})
        if not sep or name not in known:
            raise _gain_error(item, name, names, known)
        try:
            values[name] = float(value)
        except ValueError:
            raise InputError(key=f"--gain {name}", expected="a number", found=repr(value)) from None
    out = {}
    for n, f in zip(names, families):
        if f.recursion:
            out[n] = paper
        else:
            mine = {k: v for k, v in values.items() if k in f.names}
            out[n] = f.gains_from_mapping(mine, key="--gain") if mine or n != "passive" else None
    return out


def _gain_error(item, name, names, known):
    """The one line for a --gain NAME=VALUE that no controller of --controller takes: which
    families take NAME (add one to --controller), or how the named ones take their gains."""
    from dobtune.model.design import CONTROLLERS

    owners = [n for n, f in CONTROLLERS.items() if not f.recursion and name in f.names]
    listed = ", ".join(names)
    take = "takes" if len(names) == 1 else "take"
    if not known:  # only the recursion's laws: their gains are --c/--lambda/--epsilon
        fix = (f"{name} is a gain of {', '.join(owners)}: add it to --controller, e.g. --controller "
               f"{owners[0]} --gain {item}" if owners else
               f"their gains are --c c1,c2,c3,c4, --lambda l1,l2 and --epsilon e1,e2")
        return InputError(f"{listed} {take} no --gain ({fix})", key="--gain",
                          expected="a baseline family in --controller (passive, skyhook, ...)", found=repr(item))
    if owners and "=" in item:
        return InputError(f"{name} is a gain of {', '.join(owners)}, not of {listed} (add it: --controller "
                          f"{','.join([*names, owners[0]])})", key="--gain",
                          expected="NAME=VALUE with NAME one of " + ", ".join(known), found=repr(item))
    return InputError(f"unknown gain '{name}'" + did_you_mean(name, known) if "=" in item else None,
                      key="--gain", expected="NAME=VALUE with NAME one of " + ", ".join(known), found=repr(item))


def _designs(args):
    """(controller names, {name: gains}, Vehicle) from the design options `simulate` and
    `response` share."""
    from dobtune.study.config import load_vehicle
    from dobtune.model.design import CONTROLLERS

    if getattr(args, "design", None):
        return design_from_file(args)
    names = [n.strip() for n in args.controller.split(",") if n.strip()]
    if not names:
        raise InputError(key="--controller", expected=" | ".join(CONTROLLERS), found=repr(args.controller))
    for n in names:
        if n not in CONTROLLERS:
            raise InputError(f"unknown controller '{n}'" + did_you_mean(n, CONTROLLERS), key="--controller",
                             expected=" | ".join(CONTROLLERS), found=repr(n))
    if getattr(args, "levelling", None) is not None and not any(CONTROLLERS[n].uses_observer for n in names):
        raise InputError(key="--levelling", expected="a controller with the disturbance observer (dobc) "
                         "in --controller", found=repr(args.controller))
    gains = _gains(args, names)
    return names, gains, load_vehicle(args.vehicle)


def load_implementation(spec):
    """--implementation: a preset name (ideal, typical) or a YAML file holding the block (at the
    top level or under an ``implementation:`` key)."""
    from dobtune.study.config import load_yaml
    from dobtune.analysis.implementation import PRESETS, Implementation

    if spec in PRESETS:
        return PRESETS[spec]
    if not os.path.exists(spec):
        close = did_you_mean(spec, PRESETS)
        raise InputError((f"no preset of that name{close}, and the file is missing" if close else
                          "the file is missing (and no preset has that name)"), key="--implementation",
                         expected="a file or one of " + ", ".join(PRESETS), found=repr(spec))
    data = load_yaml(spec, "implementation YAML file")
    if isinstance(data, dict) and set(data) == {"implementation"}:
        data = data["implementation"]
    name = os.path.splitext(os.path.basename(spec))[0]
    return Implementation.from_mapping(data, source=spec, name=name)


def parse_road_spec(text, option="--road"):
    """The road mapping a study's ``road:`` takes, from one option value.

    ``TYPE[,KEY=VALUE...]``, e.g. ``iso8608,road_class=C,speed=20`` or ``bump,height=0.05``
    (``csv,file=road.csv`` reads a file relative to the working directory). Values are numbers
    where they parse as numbers. The mapping is validated by the study schema, so a bad key or
    value gets the same message as in a study file. Returns the validated mapping (defaults
    filled in); :func:`road_from_spec` builds the road.
    """
    from dobtune.study import ROAD, StudyError, _Checker

    parts = [p.strip() for p in str(text).split(",")]
    if not parts[0]:
        raise InputError(key=option, expected="TYPE[,KEY=VALUE...], e.g. bump,height=0.05", found=repr(text))
    spec = {}
    if "=" not in parts[0]:
        spec["type"] = parts.pop(0)
    for item in parts:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(key=option, expected="KEY=VALUE after the road type", found=repr(item))
        spec[key.strip()] = _scalar(value.strip())
    checker = _Checker(option, {})
    road = checker.check(spec, ROAD, ["road"])
    if checker.problems:
        raise StudyError(checker.problems)
    return road


def require_stationary_road(args):
    """``--stationary`` needs ``--road iso8608,...``: refused in one line that says what to type."""
    if not getattr(args, "stationary", False):
        return
    kind = str(args.road or "").split(",")[0].strip()
    if kind != "iso8608":
        raise InputError("needs a stationary random road: add --road iso8608,road_class=C,speed=20 "
                         "(any ISO 8608 class and speed, m/s)", key="--stationary",
                         expected="--road iso8608,...", found=f"--road {args.road}" if args.road else "no --road")


def road_from_spec(text, option="--road"):
    """The :class:`~dobtune.model.road.Road` of one ``--road`` value (see :func:`parse_road_spec`)."""
    from dobtune.study import make_road

    return make_road(parse_road_spec(text, option), os.path.join(os.getcwd(), option))


def design_options(p):
    """The gain and coordinate options shared by simulate and assess (defaults: the paper's gains)."""
    from dobtune import PAPER_GAINS
    from dobtune.model.design import COORDINATES

    c, lam, eps = PAPER_GAINS[:4], PAPER_GAINS[4:6], PAPER_GAINS[6:8]
    p.add_argument("--c", default=None, help=f"c1..c4 of the paper's laws (backstepping, dobc) in 1/s "
                                             f"(default {c[0]:g}s, the paper's)")
    p.add_argument("--lambda", dest="lam", default=None,
                   help=f"lambda1,lambda2 of dobc in 1/s (default {lam[0]:g}s, the paper's)")
    p.add_argument("--epsilon", default=None,
                   help=f"eps1,eps2 of dobc; inf allowed (default {eps[0]:g}s, the paper's)")
    p.add_argument("--gain", action="append", metavar="NAME=VALUE",
                   help="a gain by name of any other family (passive: spring_stiffness, damping; skyhook: c_sky; "
                        "skyhook-groundhook: c_sky, c_gnd; statefb: k_body, k_body_rate, k_wheel, k_wheel_rate; "
                        "lqr: q_acc, q_travel, q_tire; dobc-reference: c1..c4, lambda1, lambda2, eps1, eps2, "
                        "k_ref, c_ref, c_sky_ref, c_gnd_ref; dobc-reference-leaky: those and leak_ref); "
                        "repeatable; the others at their family's defaults")
    p.add_argument("--coordinates", default=COORDINATES[0], choices=list(COORDINATES))
    p.add_argument("--omega", type=positive("--omega"), default=None,
                   help="time scale of scaled coordinates, rad/s (default sqrt(Kt*Mb/(Mus*(Mb+Mus))))")
    p.add_argument("--levelling", type=parse_levelling, default=None, metavar="TAU", help=LEVELLING_HELP)


def size_options(parser):
    from dobtune.study import MAX_POINTS, MAX_SAMPLES

    parser.add_argument("--max-points", type=count("--max-points", 1), default=MAX_POINTS,
                        help=f"refuse a study with more points ({MAX_POINTS})")
    parser.add_argument("--max-samples", type=count("--max-samples", 1), default=MAX_SAMPLES,
                        help=f"refuse a scenario with more output samples per signal ({MAX_SAMPLES})")


def _window(text):
    """--window: auto, or T0,T1 in seconds (0 <= T0 < T1)."""
    if text == "auto":
        return text
    try:
        t0, t1 = (float(x) for x in text.split(","))
    except ValueError:
        t0 = t1 = None
    if t0 is None or not (math.isfinite(t0) and math.isfinite(t1) and 0 <= t0 < t1):
        raise argparse.ArgumentTypeError(f"expected auto or T0,T1 (s, 0 <= T0 < T1); found {text!r}")
    return [t0, t1]


def _formats(text):
    """--formats: a comma-separated list of the figure formats."""
    from dobtune.study.nodes import FIGURE_FORMATS

    out = [x.strip() for x in text.split(",")]
    if not out or any(x not in FIGURE_FORMATS for x in out):
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of {', '.join(FIGURE_FORMATS)}; "
                                         f"found {text!r}")
    return out


def terminal_table_options(parser, digits=True):
    """--columns decision|all, --wide and --digits of a table printed to the terminal."""
    parser.add_argument("--columns", choices=["decision", "all"], default="decision",
                        help="decision (default): status, the objective, vs passive, the limited quantities "
                             "with their margins, and each design's gains below; all: every metric and gain")
    parser.add_argument("--wide", action="store_true",
                        help="print the whole table (default: at most 100 characters wide; the rest is named)")
    if digits:
        parser.add_argument("--digits", type=count("--digits", 1), default=4,
                            help="significant digits of the numbers (4)")


def figure_options(parser):
    """Options of `dobtune report` over the study's report.figures (none given: the study's)."""
    parser.add_argument("--figure-size", choices=("one", "two"), default=None,
                        help="figure width: one column (3.5 in) or two (7.2 in)")
    parser.add_argument("--window", type=_window, default=None, metavar="auto|T0,T1",
                        help="time axis of the time histories (auto: follows the road's events)")
    parser.add_argument("--formats", type=_formats, default=None, metavar="png,pdf,svg",
                        help="figure file formats")
    parser.add_argument("--footer", action=argparse.BooleanOptionalAction, default=None,
                        help="print the provenance line under each figure")
    parser.add_argument("--annotate", action=argparse.BooleanOptionalAction, default=None,
                        help="draw each figure's title and notes in it (default: in its caption file only)")
    parser.add_argument("--overlay", action=argparse.BooleanOptionalAction, default=None,
                        help="a sweep's cases overlaid: one figure per signal and scenario, a panel per design "
                             "and a line per case (overlay_<scenario>_<signal>)")


def figure_overrides(args):
    """report.figures keys given on the command line (for FigureSettings.of)."""
    return {"size": args.figure_size, "window": args.window, "formats": args.formats, "footer": args.footer,
            "annotate": args.annotate, "overlay": getattr(args, "overlay", None)}


# --- --design FILE (docs/export.md): a design file in place of the design options ---------------
#: the design options a design file replaces (argparse dests)
DESIGN_DESTS = ("controller", "c", "lam", "epsilon", "gain", "coordinates", "omega", "levelling", "observer",
                "vehicle")


def add_design_file(parser):
    """--design FILE on ``parser``, added after its design options (whose defaults it records, so
    that one given beside --design is refused rather than silently overridden)."""
    parser.add_argument("--design", default=None, metavar="FILE",
                        help="a design file (YAML or JSON, from tune --save-design or run): its family, "
                             "coordinates, gains, levelling and car replace the design options")
    parser.set_defaults(design_defaults={d: parser.get_default(d) for d in DESIGN_DESTS})


def design_from_file(args):
    """(names, {name: gains}, Vehicle) of ``--design FILE`` (:func:`_designs`' result), with the
    file's coordinates, omega, levelling and observer set on ``args``; a design option given
    beside it is an error."""
    from dobtune.study.designs import load_design_file

    for dest, default in args.design_defaults.items():
        if hasattr(args, dest) and getattr(args, dest) != default:
            option = "--" + {"lam": "lambda"}.get(dest, dest)
            raise InputError(key=option, expected="no design option beside --design (the file holds the design)",
                             found=f"{option} and --design {args.design}")
    df = load_design_file(args.design, "--design")
    args.controller, args.coordinates, args.omega, args.levelling = (df.controller, df.coordinates, df.omega,
                                                                     df.levelling)
    if hasattr(args, "observer"):
        args.observer = df.observer
    args.design_file = df
    return [df.controller], {df.controller: df.gains_object()}, df.vehicle
