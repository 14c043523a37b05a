"""`dobtune bound --causal`: the least stationary RMS any causal linear controller reaches on an
ISO 8608 road (:func:`dobtune.analysis.causal.causal_limit`)."""
from __future__ import annotations

import json
import sys

from dobtune.cli.options import EXIT_INFEASIBLE, EXIT_OK, _json_default, core_names, road_from_spec
from dobtune.cli.tables import format_table
from dobtune.errors import InputError

#: options of the full-preview bound that mean nothing to the causal one (attribute, option)
PREVIEW_ONLY = (("tire_contact", "--tire-contact"), ("travel_limit", "--travel-limit"),
                ("force_limit", "--force-limit"), ("dt", "--dt"), ("t_end", "--t-end"))


def _preview_defaults():
    """The parser's defaults of :data:`PREVIEW_ONLY` (a value other than these was typed)."""
    import inspect

    from dobtune.analysis.bound import BoundLimits, physical_bound

    sig = inspect.signature(physical_bound).parameters
    return {"tire_contact": False, "travel_limit": BoundLimits.travel, "force_limit": BoundLimits.force,
            "dt": sig["dt"].default, "t_end": sig["t_end"].default}


def check_causal_options(args):
    """Refuse the causal options without ``--causal`` and the preview-only flags with it."""
    if not args.causal:
        for attr, opt in (("travel_rms_limit", "--travel-rms-limit"), ("objective", "--objective")):
            if getattr(args, attr, None) is not None:
                raise InputError(key=opt, expected="only with --causal", found=repr(getattr(args, attr)))
        return
    defaults = _preview_defaults()
    for attr, opt in PREVIEW_ONLY:
        if getattr(args, attr, defaults[attr]) != defaults[attr]:
            raise InputError(key=opt, expected="no such option with --causal (the preview bound's, over a horizon "
                             "and peaks; the causal limit takes --travel-rms-limit, --tire-load-rms-limit)",
                             found=repr(getattr(args, attr)))


def _metric_rows(out):
    from dobtune.analysis.frequency import STATIONARY_METRICS

    return [[m, out[m], out["band"][m], out["preview_band"].get(m), out["passive"][m]] for m in STATIONARY_METRICS]


def cmd_bound_causal(args):
    """Run `bound --causal` (exit 0, or 4 when no causal controller meets the limits)."""
    from dobtune.analysis.causal import CausalInfeasible, CausalLimits, causal_limit
    from dobtune.study.config import load_vehicle

    check_causal_options(args)
    if not args.road:
        raise InputError(key="--road", expected="an iso8608 road with --causal, e.g. iso8608,road_class=C,speed=20",
                         found="none")
    road = road_from_spec(args.road)
    vehicle = load_vehicle(args.vehicle)
    objective = args.objective or "acc_wk_rms"
    with core_names():
        limits = CausalLimits(args.travel_rms_limit, args.tire_load_rms_limit)
    try:
        with core_names():  # the core names the road "road": say the option
            res = causal_limit(vehicle, road, limits, objective)
    except CausalInfeasible as err:
        print(f"dobtune: {err}", file=sys.stderr)
        if args.json:
            print(json.dumps({"status": "infeasible", "kind": "causal", "reason": str(err), "objective": objective,
                              "acc_rms": None, "limits": {"travel_rms": limits.travel_rms,
                                                          "tire_load_rms": limits.tire_load_rms},
                              "road": road.describe()}, indent=2, default=_json_default))
        return EXIT_INFEASIBLE
    out = res.as_dict()
    if args.json:
        print(json.dumps(out, indent=2, default=_json_default))
        return EXIT_OK
    lim = out["limits"]
    tire = "none" if lim["tire_load_rms"] is None else f"{lim['tire_load_rms']:g} N"
    print(f"causal limit (H2, full state, {objective}) on the iso8608 class {road.road_class} road at "
          f"{road.speed:g} m/s; travel RMS <= {lim['travel_rms']:.4g} m ({lim['travel_rms_from']}), "
          f"tire-load RMS <= {tire}")
    print(format_table(["", "causal limit (white road velocity)", "same loop, road's band",
                        "full-preview floor, road's band", "passive (white)"], _metric_rows(out)))
    print(f"active limits: {', '.join(out['active']) or 'none'}; weights: travel {out['weights']['travel']:.4g}, "
          f"tire_load {out['weights']['tire_load']:.4g}; objective value {out['objective_value']:.4g}")
    print("compare designs' white-road RMS with the causal limit and their band RMS with the full-preview "
          "floor (docs/causal.md)")
    return EXIT_OK
