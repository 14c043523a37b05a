"""The `dobtune` command.

Exit codes: 0 done, 2 bad input, 3 a design refused (simulate), 4 no feasible design (tune),
5 a tuned design failed its verification (tune) or a point failed (run), 6 the best design
found is verified but no start converged to it (tune: unconverged), 7 the report is incomplete:
point files missing or unreadable (report, run), 130 interrupted (SIGINT, Ctrl-C), 143
stopped by SIGTERM.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys

from dobtune import __version__
from dobtune.errors import DobtuneError, InputError

EXIT_OK, EXIT_INPUT, EXIT_REFUSED, EXIT_INFEASIBLE, EXIT_FAILED = 0, 2, 3, 4, 5
EXIT_UNCONVERGED, EXIT_INCOMPLETE = 6, 7


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line, exit 2."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # '-1,200' is a (bad) value, not an option: let the converters say what is wrong with it
        self._negative_number_matcher = re.compile(r"^-\d|^-\.\d|^-inf")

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


def _positive(option):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            v = None
        if v is None or not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"expected a positive number; found {text!r}")
        return v
    return conv


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def format_table(header, rows):
    """A plain text table: header is a list of column titles, rows lists of cells."""
    cells = [[str(h) for h in header]] + [[_fmt(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = []
    for k, r in enumerate(cells):
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def simulation_table(evaluations):
    """One column per controller: metrics, then diagnostics; refusals listed below."""
    from dobtune.sim.metrics import METRIC_NAMES, METRIC_UNITS

    header = ["metric"] + [e.label for e in evaluations]
    rows = []
    for k in METRIC_NAMES:
        rows.append([f"{k} [{METRIC_UNITS[k]}]"] +
                    [e.metrics[k] if e.metrics else "refused" for e in evaluations])
    rows.append(["theorem conditions"] + [e.theorem_conditions for e in evaluations])
    rows.append(["max |gain|"] + [e.assessment.diagnostics.max_abs_gain for e in evaluations])
    rows.append(["fastest pole [rad/s]"] + [e.assessment.diagnostics.fastest_pole for e in evaluations])
    rows.append(["slowest pole [rad/s]"] + [e.assessment.diagnostics.slowest_pole for e in evaluations])
    rows.append(["stable"] + [e.assessment.diagnostics.stable for e in evaluations])
    text = format_table(header, rows)
    notes = [f"{e.label} refused: {e.assessment.reason}" for e in evaluations if not e.realizable]
    return text + ("\n\n" + "\n".join(notes) if notes else "")


def _sim_options(args):
    from dobtune.sim.simulate import SimOptions
    return SimOptions(t_end=args.t_end, dt=args.dt, reltol=args.reltol, abstol=args.abstol)


def _designs(args):
    """(controller names, Gains, Vehicle) from the design options `simulate` and `response` share."""
    from dobtune.study.config import load_vehicle
    from dobtune.model.design import CONTROLLERS

    names = [n.strip() for n in args.controller.split(",") if n.strip()]
    if not names:
        raise InputError(key="--controller", expected=" | ".join(CONTROLLERS), found=repr(args.controller))
    for n in names:
        if n not in CONTROLLERS:
            raise InputError(key="--controller", expected=" | ".join(CONTROLLERS), found=repr(n))
    gains = _gains(args)
    return names, gains, load_vehicle(args.vehicle)


def cmd_simulate(args):
    from dobtune.sim.evaluation import evaluate

    names, gains, vehicle = _designs(args)
    road = None
    if args.road is not None:
        road = road_from_spec(args.road)
    if args.stationary:
        return _stationary(args, names, gains, vehicle, road)
    options = _sim_options(args)
    implementation = load_implementation(args.implementation) if args.implementation else None
    if args.plot:
        _writable_folder("--plot", args.plot)
    evals = [evaluate(n, gains, args.coordinates, observer=args.observer, vehicle=vehicle, road=road, options=options,
                      omega=args.omega) for n in names]
    implemented = None
    if implementation is not None:
        from dobtune.analysis.implementation import assess
        implemented = [assess(e.loop.design, gains, implementation, options) if e.realizable else None
                       for e in evals]
    if args.plot:
        from dobtune.report.plots import plot_evaluations
        paths = plot_evaluations(evals, args.plot)
        print(f"figures: {', '.join(paths)}", file=sys.stderr)
    if args.json:
        out = [e.as_dict() for e in evals]
        for d, r in zip(out, implemented or ()):
            d["implementation"] = r.as_dict() if r else None
        print(json.dumps(out, indent=2, default=_json_default))
    else:
        print(simulation_table(evals))
        if implemented is not None:
            print(f"\non implementation '{implementation.name}':")
            print(implemented_table(evals, implemented))
    return EXIT_OK if all(e.realizable for e in evals) else EXIT_REFUSED


def _gains(args):
    """The Gains of --c/--lambda/--epsilon, and --omega checked against --coordinates."""
    from dobtune.model.design import Gains

    gains = Gains(_numbers(args.c, 4, "--c"), _numbers(args.lam, 2, "--lambda"),
                  _numbers(args.epsilon, 2, "--epsilon", allow_inf=True))
    if args.omega is not None and args.coordinates != "scaled":
        raise InputError(key="--omega", expected="--coordinates scaled (omega is its time scale)",
                         found=f"--coordinates {args.coordinates}")
    return gains


def load_implementation(spec):
    """--implementation: a preset name (ideal, typical) or a YAML file holding the block (at the
    top level or under an ``implementation:`` key)."""
    from dobtune.study.config import load_yaml
    from dobtune.analysis.implementation import PRESETS, Implementation

    if spec in PRESETS:
        return PRESETS[spec]
    if not os.path.exists(spec):
        raise InputError(key="--implementation", expected="a file or one of " + ", ".join(PRESETS),
                         found=repr(spec))
    data = load_yaml(spec, "implementation YAML file")
    if isinstance(data, dict) and set(data) == {"implementation"}:
        data = data["implementation"]
    name = os.path.splitext(os.path.basename(spec))[0]
    return Implementation.from_mapping(data, source=spec, name=name)


def _rung_cells(r):
    """Stability, margins, noise and two metrics of an assessed rung, for a table."""
    if r is None:
        return ["refused"] + ["-"] * 9
    m, mg = r.metrics or {}, r.margins
    return ["yes" if r.stable else "unstable", r.spectral_radius, mg["crossover"], mg["gain_margin"],
            mg["phase_margin"], None if mg["delay_margin"] is None else 1e3 * mg["delay_margin"],
            r.noise_force_rms, m.get("acc_rms"), m.get("force_peak"), m.get("susp_travel_peak")]


RUNG_HEADER = ["stable", "spectral radius", "crossover [rad/s]", "gain margin", "phase margin [deg]",
               "delay margin [ms]", "noise force RMS [N]", "acc_rms [m/s^2]", "force_peak [N]",
               "susp_travel_peak [m]"]


def implemented_table(evals, rungs):
    """One row per controller: its assessment on one implementation."""
    return format_table(["controller"] + RUNG_HEADER, [[e.label] + _rung_cells(r) for e, r in zip(evals, rungs)])


def cmd_assess(args):
    from dobtune.study.config import load_vehicle
    from dobtune.sim.evaluation import evaluate
    from dobtune.analysis.implementation import assess_ladder

    gains = _gains(args)
    vehicle = load_vehicle(args.vehicle)
    options = _sim_options(args)
    ev = evaluate(args.controller, gains, args.coordinates, observer="nominal", vehicle=vehicle, options=options,
                  omega=args.omega)
    if not ev.realizable:
        print(f"dobtune: {ev.label} refused: {ev.assessment.reason}", file=sys.stderr)
        if args.json:
            print("[]")
        return EXIT_REFUSED
    rungs = assess_ladder(ev.loop.design, gains, options)
    if args.json:
        print(json.dumps([r.as_dict() for r in rungs], indent=2, default=_json_default))
    else:
        print(f"{ev.label} on '{vehicle.name}', paper bump, T = {options.t_end:g} s")
        print(format_table(["rung"] + RUNG_HEADER, [[r.name] + _rung_cells(r) for r in rungs]))
    return EXIT_OK


def _stationary(args, names, gains, vehicle, road):
    """`simulate --stationary`: exact RMS values on a stationary ISO 8608 road, no integration."""
    from dobtune.analysis.frequency import STATIONARY_METRICS, band_hz, describe, judge, stationary_metrics

    if road is None or road.describe().get("type") != "iso8608":
        raise InputError(key="--stationary", expected="--road iso8608,... (a stationary random road)",
                         found=repr(args.road))
    if args.plot:
        raise InputError(key="--plot", expected="no --plot with --stationary (see dobtune response)",
                         found=repr(args.plot))
    evals = [judge(n, gains, args.coordinates, observer=args.observer, vehicle=vehicle, omega=args.omega, road=road)
             for n in names]
    f1, f2 = band_hz(road)
    out = []
    for e in evals:
        d = describe(e)
        d["metrics"] = stationary_metrics(e, road)
        d["settings"]["stationary"] = {"method": "integral of |H|^2 times the road PSD over its band",
                                       "band_hz": [f1, f2]}
        out.append(d)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        header = ["metric"] + [e.label for e in evals]
        rows = [[k] + [d["metrics"][k] if d["metrics"] else "refused" for d in out]
                for k in STATIONARY_METRICS]
        rows.append(["stable"] + [e.assessment.diagnostics.stable for e in evals])
        notes = [f"{e.label} refused: {e.assessment.reason}" for e in evals if not e.realizable]
        print(f"stationary RMS on {road.describe()['road_class']} at {road.speed:g} m/s, "
              f"band {f1:.4g}-{f2:.4g} Hz (SI units)")
        print(format_table(header, rows) + ("\n\n" + "\n".join(notes) if notes else ""))
    return EXIT_OK if all(e.realizable for e in evals) else EXIT_REFUSED


def _frequencies(text):
    if text is None:
        return None
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            v = math.nan
        if not math.isfinite(v) or v <= 0:
            raise InputError(key="--freq", expected="positive frequencies in Hz, comma-separated", found=repr(p))
        out.append(v)
    if not out:
        raise InputError(key="--freq", expected="positive frequencies in Hz, comma-separated", found=repr(text))
    return out


def cmd_response(args):
    from dobtune.analysis.frequency import judge, transmissibility

    names, gains, vehicle = _designs(args)
    freq = _frequencies(args.freq)
    if args.plot:
        _writable_folder("--plot", args.plot)
    evals = [judge(n, gains, args.coordinates, observer=args.observer, vehicle=vehicle, omega=args.omega)
             for n in names]
    results = [transmissibility(e, freq) for e in evals]
    if args.plot:
        from dobtune.report.plots import plot_transmissibility
        good = [r for r in results if r is not None]
        passive = None
        if good and not any(r.controller == "passive" for r in good):
            passive = transmissibility(judge("passive", gains, vehicle=vehicle), freq)
        paths = plot_transmissibility(good, args.plot, reference=passive) if good else []
        print(f"figures: {', '.join(paths)}", file=sys.stderr)
    if args.json:
        out = []
        for e, r in zip(evals, results):
            if r is not None:
                out.append(r.as_dict())
            else:
                from dobtune.analysis.frequency import describe
                out.append(dict(describe(e), frequency_hz=None, magnitude=None))
        print(json.dumps(out, indent=2))
    else:
        for e, r in zip(evals, results):
            if r is None:
                print(f"{e.label} refused: {e.assessment.reason}")
                continue
            print(f"{r.label}: |H| per metre of road height (wheel hop {r.wheel_hop_hz:.3g} Hz)")
            header = ["f [Hz]", *r.magnitude]
            step = max(1, len(r.frequency_hz) // 25) if freq is None else 1
            rows = [[f, *(r.magnitude[k][i] for k in r.magnitude)]
                    for i, f in enumerate(r.frequency_hz) if i % step == 0]
            print(format_table(header, rows))
    return EXIT_OK if all(e.realizable for e in evals) else EXIT_REFUSED


def _writable_folder(option, path):
    """Create ``path`` if needed; a path that cannot be a writable folder is bad input."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as err:
        raise InputError(key=option, expected="a folder that can be created and written",
                         found=f"{path!r} ({err.strerror})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(key=option, expected="a writable folder", found=f"{path!r} (permission denied)")


def _gain_text(v):
    if v is None:
        return "-"
    if v == "inf" or v == float("inf"):
        return "inf"
    return f"{v:.4g}"


def comparison_table(rows):
    """The tuned-versus-paper comparison: one line per design, gains beside the metrics."""
    from dobtune.sim.metrics import METRIC_NAMES
    from dobtune.sim.metrics import at_bounds_text

    header = ["design", "gains", "status", "c1", "c2", "c3", "c4", "lambda1", "lambda2", "eps1", "eps2",
              *METRIC_NAMES, "within limits", "at bounds"]
    body = []
    for r in rows:
        g = r.gains or {}
        gains = (g.get("c") or [None] * 4) + (g.get("lambda") or [None] * 2) + (g.get("epsilon") or [None] * 2)
        body.append([r.label, r.source, r.status] + [_gain_text(v) for v in gains]
                    + [r.metrics[k] if r.metrics else "-" for k in METRIC_NAMES] + [r.within_limits]
                    + [at_bounds_text(r.at_bounds) if r.at_bounds is not None else "-"])
    text = format_table(header, body)
    notes = [f"{r.label} [{r.source}] {r.status}: {r.reason}" for r in rows if r.reason]
    return text + ("\n\n" + "\n".join(notes) if notes else "")


def _progress(label):
    def report(k, n, r):
        obj = f"{r.objective:.5g}" if math.isfinite(r.objective) else "-"
        which = "paper's gains" if r.index == n - 1 else f"start {r.index + 1}"
        print(f"[{label}] {k}/{n} done ({which}): {r.status}, objective {obj}, "
              f"{r.iterations} iterations, {r.seconds:.1f} s", file=sys.stderr, flush=True)
    return report


def _parse_fix(items):
    from dobtune import GAIN_NAMES

    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in GAIN_NAMES:
            raise InputError(key="--fix", expected="NAME=VALUE with NAME one of " + ", ".join(GAIN_NAMES),
                             found=repr(item))
        try:
            v = float(value)
        except ValueError:
            raise InputError(key=f"--fix {name}", expected="a number", found=repr(value)) from None
        out[name] = v
    return tuple(out.items())


def _parse_bounds(items):
    from dobtune import GAIN_NAMES

    out = {}
    for item in items or []:
        name, sep, rng = item.partition("=")
        lo, sep2, hi = rng.partition(":")
        if not sep or not sep2 or name.strip() not in GAIN_NAMES:
            raise InputError(key="--bound", expected="NAME=LOW:HIGH", found=repr(item))
        try:
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise InputError(key=f"--bound {name}", expected="two numbers LOW:HIGH", found=repr(rng)) from None
        lo_v, hi_v = out[name.strip()]
        if not 0 < lo_v < hi_v < math.inf:
            raise InputError(key=f"--bound {name.strip()}", expected="0 < LOW < HIGH < inf", found=repr(rng))
    return tuple(out.items())


def _count(option, lo):
    def conv(text):
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or v < lo:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {lo}; found {text!r}")
        return v
    return conv


def cmd_tune(args):
    from dobtune.model.design import CONTROLLERS
    from dobtune.study.config import load_vehicle
    from dobtune.tune import (STATUS_INFEASIBLE, STATUS_OPTIMAL, STATUS_UNCONVERGED, Limits, SolverSettings,
                       TuningProblem, comparison)

    coords = args.coordinates or CONTROLLERS[args.controller].default_coordinates(tuned=True)
    vehicle = load_vehicle(args.vehicle)
    try:
        problem = TuningProblem(controller=args.controller, coordinates=coords, vehicle=vehicle,
                                options=_sim_options(args), fixed=_parse_fix(args.fix),
                                bounds=_parse_bounds(args.bound),
                                limits=Limits(args.travel_limit, args.force_limit, args.tire_load_limit),
                                theorem=not args.no_theorem, gain_cap=args.gain_cap)
    except InputError as err:
        # the problem names its fields (fix, bounds); say the options the user typed
        field, _, rest = str(err.key or "").partition(" ")
        option = {"fix": "--fix", "bounds": "--bound"}.get(field)
        if option is None:
            raise
        raise InputError(err.detail, source=err.source, key=f"{option} {rest}" if rest else option,
                         expected=err.expected, found=err.found) from None
    settings = SolverSettings(starts=args.starts, seed=args.seed, jobs=args.jobs, max_iter=args.max_iter,
                              constraints=args.constraints, max_seconds=args.max_seconds)
    if not args.json:
        print(f"tuning {problem.controller} in {coords} coordinates on '{vehicle.name}', bump road, "
              f"T = {problem.options.t_end:g} s; limits {problem.limits.travel:g} m, "
              f"{problem.limits.force:g} N; {settings.starts} + 1 starts, seed {settings.seed}, "
              f"{settings.jobs} job(s)", file=sys.stderr, flush=True)
    from dobtune.tune import tune
    main = tune(problem, settings, progress=_progress(problem.controller))
    rows, tuned = comparison(problem, settings, progress=_progress("comparison"), tuned={problem.controller: main})
    if args.json:
        out = main.as_dict()
        out["comparison"] = [r.as_dict() for r in rows]
        print(json.dumps(out, indent=2, default=_json_default))
    else:
        print(tuning_summary(main))
        print()
        print("comparison under the same limits:")
        print(comparison_table(rows))
    if main.status == STATUS_OPTIMAL:
        return EXIT_OK
    if main.status == STATUS_UNCONVERGED:
        return EXIT_UNCONVERGED
    return EXIT_INFEASIBLE if main.status == STATUS_INFEASIBLE else EXIT_FAILED


def _json_default(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return str(v)


def tuning_summary(res):
    """A readable summary of a TuningResult."""
    from dobtune.sim.metrics import at_bounds_text

    lines = [f"status: {res.status} ({res.message})"]
    if res.status == "unconverged":
        lines.append("NOT AN OPTIMUM: the gains below are within the limits and verified, but no "
                     "start converged to them.")
    elif res.status != "optimal":
        lines.append("NOT A TUNED DESIGN: the gains below are the least-violating point found.")
    g = res.evaluation.gains_dict() if res.evaluation else None
    if g:
        parts = [f"{k} = " + ", ".join(_gain_text(v) for v in vals) for k, vals in g.items() if vals]
        lines.append("gains: " + "; ".join(parts))
        lines.append("at a bound of the search box: " + at_bounds_text(res.at_bounds)
                     + ("  (the optimum would go further: widen --bound or accept it)" if res.at_bounds else ""))
    if res.constraints:
        lines.append("constraints (re-simulated):")
        for name, c in res.constraints.items():
            sense = c.get("sense", "<=")
            v, lim = c["value"], c["limit"]
            ok = (v > lim) if sense == ">" else (v <= lim)
            margin = (v - lim) / lim if sense == ">" else (lim - v) / lim
            lines.append(f"  {name:18s} {v:.5g} {sense} {lim:.5g}   margin {100 * margin:+.1f}%"
                         f"{'' if ok else '   VIOLATED'}")
    if res.metrics:
        lines.append("metrics: " + ", ".join(f"{k} {v:.4g}" for k, v in res.metrics.items()))
    lines.append(f"{len(res.starts)} starts in {res.seconds:.1f} s")
    return "\n".join(lines)


def _load(args):
    from dobtune.study import load_study

    return load_study(args.file, [_override(x) for x in args.set or []], max_points=args.max_points,
                      max_samples=args.max_samples)


def predicted_work(study):
    """'N tuning(s) (S IPOPT starts), M simulation(s)': what running ``study`` will compute.

    A fixed point is one simulation; a tuned point is one tuning of ``solver.starts`` + 1
    starts (the paper's gains), then one simulation of the paper's gains, and for a robust
    point the tuned design and the passive car on every scenario (the simulations inside a
    tuning, its verification and the passive normalisation, are not counted).
    """
    pts = study.points()
    tuned = [p for p in pts if p.tuned]
    starts = sum(p.doc["solver"]["starts"] + 1 for p in tuned)
    sims = sum(1 for p in pts if not p.tuned)
    sims += sum(1 + 2 * len(p.evaluated_on or ()) for p in tuned)
    return f"{len(tuned)} tuning(s) ({starts} IPOPT starts), {sims} simulation(s)"


def cmd_validate(args):
    study = _load(args)
    pts = study.points()
    tuned = sum(p.tuned for p in pts)
    print(f"{args.file}: valid study '{study.name}': {len(pts)} point(s) "
          f"({tuned} tuned, {len(pts) - tuned} simulated); running it computes {predicted_work(study)}")
    return EXIT_OK


def _override(text):
    from dobtune.study import parse_override
    return parse_override(text)


def _folders_or_nothing(option, paths):
    """Each path is a folder or does not exist yet (checked before anything is written)."""
    for path in paths:
        if os.path.exists(path) and not os.path.isdir(path):
            raise InputError(key=option, expected=f"a folder (or nothing) at {path!r}", found="a file")


def cmd_run(args):
    from dobtune.study.runner import mark_interrupted, results_dir, run_study

    study = _load(args)
    out = results_dir(args.out, study.name)  # refuse a name that escapes the root before writing
    _folders_or_nothing("--out", [args.out, out, os.path.join(out, "points"), os.path.join(out, "report")])
    scheduler, own = args.scheduler, False
    if scheduler is not None:
        from dobtune.study.runner import _dask_client
        scheduler, own = _dask_client(scheduler)  # a bad address is refused before any output
    try:
        _writable_folder("--out", args.out)
        print(f"running '{study.name}': {len(study.points())} point(s) -> "
              f"{os.path.join(args.out, study.name)}", file=sys.stderr, flush=True)
        manifest = run_study(study, args.out, jobs=args.jobs, scheduler=scheduler, force=args.force,
                             progress=not args.quiet)
    finally:
        if own:
            scheduler.close()
    try:
        complete = _report(manifest["dir"])
    except KeyboardInterrupt:  # the points are stored; the report is not: the run is not complete
        mark_interrupted(manifest["dir"], manifest)
        raise
    bad = [p for p in manifest["points"] if p["status"] in ("failed", "error")]
    return EXIT_FAILED if bad else EXIT_OK if complete else EXIT_INCOMPLETE


def _report(directory):
    """Write the report of ``directory``; every missing or unreadable point file is named on
    stderr (one line each). True when every point of the manifest was read."""
    from dobtune.report import ReportProgress, load_results, write_report

    progress = ReportProgress(sys.stderr)
    results = load_results(directory, progress)
    for problem in results.unreadable:
        print(f"dobtune: warning: {problem}", file=sys.stderr)
    paths = write_report(directory, progress, results)
    print(f"report: {os.path.join(directory, 'report')} ({len(paths)} files)")
    if results.unreadable:
        print(f"dobtune: error: the report is incomplete: {len(results.unreadable)} of "
              f"{len(results.manifest['points'])} point file(s) missing or unreadable", file=sys.stderr)
    return not results.unreadable


def cmd_report(args):
    if not os.path.isdir(args.dir) or not os.path.exists(os.path.join(args.dir, "manifest.json")):
        raise InputError(source=args.dir, expected="a study results folder (with manifest.json)",
                         found="no manifest.json")
    _writable_folder("DIR", os.path.join(args.dir, "report"))
    return EXIT_OK if _report(args.dir) else EXIT_INCOMPLETE


def cmd_schema(args):
    from dobtune.study import json_schema

    print(json.dumps(json_schema(), indent=2))
    return EXIT_OK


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


def road_from_spec(text, option="--road"):
    """The :class:`~dobtune.model.road.Road` of one ``--road`` value (see :func:`parse_road_spec`)."""
    from dobtune.study import make_road

    return make_road(parse_road_spec(text, option), os.path.join(os.getcwd(), option))


def _scalar(text):
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def cmd_bound(args):
    from dobtune.analysis.bound import BoundInfeasible, BoundLimits, physical_bound
    from dobtune.study.config import load_vehicle

    road = road_from_spec(args.road) if args.road else None
    vehicle = load_vehicle(args.vehicle)
    limits = BoundLimits(args.travel_limit, args.force_limit, args.tire_load_rms_limit, args.tire_contact)
    if args.dt > args.t_end / 2:
        raise InputError(key="--dt", expected=f"at most half of --t-end ({args.t_end / 2:g} s)", found=repr(args.dt))
    try:
        out, _ = physical_bound(vehicle, road, limits, t_end=args.t_end, dt=args.dt)
    except BoundInfeasible as err:
        print(f"dobtune: {err}", file=sys.stderr)
        return EXIT_INFEASIBLE
    if args.json:
        print(json.dumps(out, indent=2, default=_json_default))
        return EXIT_OK
    p = out["passive"]
    rows = [["acc_rms [m/s^2]", out["acc_rms"], p["acc_rms"]],
            ["acc_rms at dt/2 [m/s^2]", out["acc_rms_half_dt"], "-"],
            ["susp_travel_peak [m]", out["susp_travel_peak"], p["susp_travel_peak"]],
            ["force_peak [N]", out["force_peak"], 0.0],
            ["tire_load_rms [N]", out["tire_load_rms"], p["tire_load_rms"]],
            ["tire_load_min [N]", out["tire_load_min"], p["tire_load_min"]]]
    print(f"physical limit (full preview) on the {out['road']['type']} road, T = {out['t_end']:g} s, "
          f"dt = {out['dt']:g} s")
    print(format_table(["", "bound", "passive"], rows))
    print(f"converged (dt vs dt/2 within 1%): {_fmt(out['converged'])}; "
          f"active limits: {', '.join(out['active']) or 'none'}")
    return EXIT_OK


def _design_options(p):
    """The gain and coordinate options shared by simulate and assess."""
    p.add_argument("--c", default="40,40,40,40", help="c1..c4 in 1/s (default 40s)")
    p.add_argument("--lambda", dest="lam", default="200,200", help="lambda1,lambda2 in 1/s (default 200s)")
    p.add_argument("--epsilon", default="0.001,0.001", help="eps1,eps2; inf allowed (default 0.001s)")
    p.add_argument("--coordinates", default="physical", choices=["physical", "scaled"])
    p.add_argument("--omega", type=_positive("--omega"), default=None,
                   help="time scale of scaled coordinates, rad/s (default sqrt(Kt*Mb/(Mus*(Mb+Mus))))")
def _size_options(parser):
    from dobtune.study import MAX_POINTS, MAX_SAMPLES

    parser.add_argument("--max-points", type=_count("--max-points", 1), default=MAX_POINTS,
                        help=f"refuse a study with more points ({MAX_POINTS})")
    parser.add_argument("--max-samples", type=_count("--max-samples", 1), default=MAX_SAMPLES,
                        help=f"refuse a scenario with more output samples per signal ({MAX_SAMPLES})")


def build_parser():
    from dobtune.model.design import CONTROLLERS, TUNABLE

    p = _Parser(prog="dobtune", description="Tune disturbance-observer-based backstepping-like "
                "control of an active quarter-car suspension.")
    p.add_argument("--version", action="version", version=f"dobtune {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    s = sub.add_parser("simulate", help="simulate controllers on the paper's bump")
    s.add_argument("--controller", default="passive,backstepping,dobc",
                   help="passive | backstepping | dobc, comma-separated (default: all three)")
    _design_options(s)
    s.add_argument("--observer", default="nominal", choices=["nominal", "printed"])
    s.add_argument("--t-end", type=_positive("--t-end"), default=3.0, help="horizon T, s (default 3)")
    s.add_argument("--dt", type=_positive("--dt"), default=1e-3, help="output grid step, s (default 1e-3)")
    s.add_argument("--reltol", type=_positive("--reltol"), default=1e-8, help="CVODES reltol (1e-8)")
    s.add_argument("--abstol", type=_positive("--abstol"), default=1e-10, help="CVODES abstol (1e-10)")
    s.add_argument("--vehicle", default=None, help="vehicle YAML file (default configs/vehicles/paper.yaml)")
    s.add_argument("--plot", default=None, metavar="DIR", help="write figures (PNG and PDF) to DIR")
    s.add_argument("--json", action="store_true", help="print a JSON array, one object per controller")
    s.add_argument("--implementation", default=None, metavar="NAME|FILE",
                   help="also run each design through an implementation: ideal, typical or a YAML file")
    s.add_argument("--road", default=None, metavar="SPEC",
                   help="road TYPE,KEY=VALUE,... with the study format's keys, e.g. iso8608,road_class=C,speed=20 "
                        "(default: the paper's bump)")
    s.add_argument("--stationary", action="store_true",
                   help="exact stationary RMS values on the --road (iso8608) from its PSD; no integration")
    s.set_defaults(func=cmd_simulate)

    a = sub.add_parser("assess", help="run one design through the implementation ladder")
    a.add_argument("--controller", default="dobc", choices=list(CONTROLLERS))
    _design_options(a)
    a.add_argument("--t-end", type=_positive("--t-end"), default=3.0, help="horizon T, s (default 3)")
    a.add_argument("--dt", type=_positive("--dt"), default=1e-3, help="output grid step, s (default 1e-3)")
    a.add_argument("--reltol", type=_positive("--reltol"), default=1e-8, help=argparse.SUPPRESS)
    a.add_argument("--abstol", type=_positive("--abstol"), default=1e-10, help=argparse.SUPPRESS)
    a.add_argument("--vehicle", default=None, help="vehicle YAML file (default configs/vehicles/paper.yaml)")
    a.add_argument("--json", action="store_true", help="print a JSON array, one object per rung")
    a.set_defaults(func=cmd_assess)

    fq = sub.add_parser("response", help="transmissibility from road height to the outputs")
    fq.add_argument("--controller", default="passive,backstepping,dobc",
                    help="passive | backstepping | dobc, comma-separated (default: all three)")
    for action in s._actions:  # the design options exactly as simulate has them
        if action.dest in ("c", "lam", "epsilon", "coordinates", "omega", "observer", "vehicle"):
            fq._add_action(action)
    fq.add_argument("--freq", default=None, metavar="F1,F2,...",
                    help="frequencies in Hz (default: 400 log-spaced from 0.1 to 100)")
    fq.add_argument("--plot", default=None, metavar="DIR", help="write the figure (PNG and PDF) to DIR")
    fq.add_argument("--json", action="store_true", help="print a JSON array, one object per controller")
    fq.set_defaults(func=cmd_response)

    t = sub.add_parser("tune", help="tune the gains (IPOPT through CVODES sensitivities)")
    t.add_argument("--controller", default="dobc", choices=list(TUNABLE))
    t.add_argument("--coordinates", default=None, choices=["scaled", "physical"],
                   help="default: scaled for dobc, physical for backstepping")
    t.add_argument("--travel-limit", type=_positive("--travel-limit"), default=0.08, help="m (0.08)")
    t.add_argument("--force-limit", type=_positive("--force-limit"), default=2500.0, help="N (2500)")
    t.add_argument("--tire-load-limit", action="store_true",
                   help="also keep |dynamic tire load| <= static load (Mb+Mus)*g")
    t.add_argument("--starts", type=_count("--starts", 0), default=8, help="space-filling starts (8)")
    t.add_argument("--seed", type=_count("--seed", 0), default=0)
    t.add_argument("--fix", action="append", metavar="NAME=VALUE", help="hold a gain at a value")
    t.add_argument("--bound", action="append", metavar="NAME=LOW:HIGH", help="bounds of a gain")
    t.add_argument("--no-theorem", action="store_true", help="do not impose lambda_j > n_j*eps_j")
    t.add_argument("--gain-cap", type=_positive("--gain-cap"), default=1e12,
                   help="largest |feedback gain| allowed (1e12)")
    t.add_argument("--constraints", default="aggregate", choices=["aggregate", "pointwise"])
    t.add_argument("--max-iter", type=_count("--max-iter", 1), default=50,
                   help="IPOPT iterations per start (50)")
    t.add_argument("--jobs", type=_count("--jobs", 1), default=min(2, os.cpu_count() or 1),
                   help="parallel processes for the starts (default: min(2, cores))")
    t.add_argument("--max-seconds", type=_positive("--max-seconds"), default=None, metavar="S",
                   help="time budget of each tuning: no start begins after it, IPOPT stops at it")
    t.add_argument("--t-end", type=_positive("--t-end"), default=3.0)
    t.add_argument("--dt", type=_positive("--dt"), default=1e-3)
    t.add_argument("--reltol", type=_positive("--reltol"), default=1e-8)
    t.add_argument("--abstol", type=_positive("--abstol"), default=1e-10)
    t.add_argument("--vehicle", default=None)
    t.add_argument("--json", action="store_true")
    t.set_defaults(func=cmd_tune)

    b = sub.add_parser("bound", help="the physical limit: least acc RMS any force achieves (full preview)")
    b.add_argument("--road", default=None, metavar="SPEC",
                   help="TYPE[,KEY=VALUE...] as a study's road, e.g. iso8608,road_class=C,speed=20 "
                   "(default: the paper's bump)")
    b.add_argument("--travel-limit", type=_positive("--travel-limit"), default=0.08, help="m (0.08)")
    b.add_argument("--force-limit", type=_positive("--force-limit"), default=2500.0, help="N (2500)")
    b.add_argument("--tire-load-rms-limit", type=_positive("--tire-load-rms-limit"), default=None,
                   help="dynamic tire-load RMS limit, N (default none)")
    b.add_argument("--tire-contact", action="store_true",
                   help="keep the dynamic tire load above minus the static load (Mb+Mus)*g")
    b.add_argument("--dt", type=_positive("--dt"), default=1e-3, help="knot spacing, s (1e-3)")
    b.add_argument("--t-end", type=_positive("--t-end"), default=3.0, help="horizon T, s (3)")
    b.add_argument("--vehicle", default=None)
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bound)

    v = sub.add_parser("validate", help="check a study file (every error at once)")
    v.add_argument("file")
    v.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a value (e.g. solver.starts=2)")
    _size_options(v)
    v.set_defaults(func=cmd_validate)

    r = sub.add_parser("run", help="run a study file and write its report")
    r.add_argument("file")
    r.add_argument("--out", default="results", help="results root (default results/)")
    r.add_argument("--jobs", type=_count("--jobs", 1), default=1, help="local worker processes (1)")
    r.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address, e.g. tcp://127.0.0.1:8786 (needs dobtune[dask])")
    r.add_argument("--force", action="store_true", help="recompute points already finished")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a value (e.g. solver.starts=2)")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    _size_options(r)
    r.set_defaults(func=cmd_run)

    rp = sub.add_parser("report", help="tables and figures from a study's stored results")
    rp.add_argument("dir")
    rp.set_defaults(func=cmd_report)

    sc = sub.add_parser("schema", help="print the study format as JSON Schema")
    sc.set_defaults(func=cmd_schema)
    return p


def main(argv=None):
    from dobtune import interrupt

    parser = build_parser()
    try:
        with interrupt.handling():
            args = parser.parse_args(argv)
            if not getattr(args, "func", None):
                parser.print_help(sys.stderr)
                return EXIT_INPUT
            return args.func(args)
    except DobtuneError as err:
        print(f"dobtune: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt as err:  # SIGINT or SIGTERM (interrupt.Interrupted): nothing half-done kept
        print(f"dobtune: interrupted by {interrupt.signal_name(err)}", file=sys.stderr, flush=True)
        return interrupt.exit_code(err)
    except BrokenPipeError:  # e.g. `dobtune simulate --json | head`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0


if __name__ == "__main__":
    sys.exit(main())
