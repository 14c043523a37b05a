"""The benchmark parts of a report: every tuned design beside the physical limit under the same
limits (table ``bound``), and the transmissibility of every design of each scenario's car
(figure and data ``response_<scenario>``).

Both read stored results only: the bounds that `dobtune run` stored in ``bounds/``
(:mod:`dobtune.study.bounds`), and what it stored with each point (its ``derived`` block,
:mod:`dobtune.study.derived`): the transmissibility of each design and of the passive car, the
stationary RMS values on the study's random roads, the bound limits a tuned design meets.
Nothing is simulated, judged or tuned here.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os

from dobtune._files import atomic_write
from dobtune.report.columns import case_text
from dobtune.report.results import SHOWN_TUNED
from dobtune.report.rows import Row, derived_of, design_fields, point_rows
from dobtune.study.bounds import BOUND_DIR, analysis_settings, bound_config, bound_hash, causal_config, read_bound
from dobtune.study.records import clean

#: the bound table's value columns (key, unit, LaTeX header, plain title; None: the column's
#: own, :func:`dobtune.report.tables.latex_header`, as in every table)
BOUND_COLUMNS = (("limits", None, None, None), ("acc_rms", "m/s^2", None, None),
                 ("ratio_to_bound", None, "ratio to bound", "ratio to bound"),
                 ("acc_rms_half_dt", "m/s^2", "$\\ddot x_s$ RMS\nat $dt/2$", "acc_rms at dt/2"),
                 ("force_peak", "N", None, None), ("susp_travel_peak", "m", None, None),
                 ("tire_load_rms", "N", None, None), ("active", None, "active\nlimits", "active limits"),
                 ("bound_converged", None, "bound\nconverged", "bound converged"))

# ---------------------------------------------------------------------------------------------
# The bound table
# ---------------------------------------------------------------------------------------------

def _names(active):
    return ", ".join(active) or "none"


def bound_groups(results):
    """The stored bounds of a report's tuned points: ordered {hash: (bound document or None, [points])}.

    Empty when the study's ``analysis.bound`` is off; points without a bound (robust, or on an
    iso8608 road without ``analysis.bound_random_roads``) are not in any group.
    """
    settings = analysis_settings(results.study)
    groups = {}
    if not settings["bound"]:
        return groups
    for p in results.points:
        if p.mode != "tuned":
            continue
        cfg = bound_config(p.spec.config, settings["bound_random_roads"])
        if cfg is None:
            continue
        h = bound_hash(cfg)
        if h not in groups:
            groups[h] = (read_bound(results.directory, h), [])
        if p not in groups[h][1]:
            groups[h][1].append(p)
    return groups


def bound_rows(results):
    """Rows of the bound table: per bound, each tuned design under its limits, then the bound."""
    rows = []
    for h, (doc, points) in bound_groups(results).items():
        res = (doc or {}).get("result") or {}
        bound = res.get("acc_rms")
        label = (doc or {}).get("label") or "-"
        limits_text = label.split(": ", 1)[-1]
        for p in points:
            row = next(r for r in point_rows(p) if r.role == "tuned")
            m = {k: row.get(k) for k in ("acc_rms", "force_peak", "susp_travel_peak", "tire_load_rms")}
            shown = row.shown and p.status in SHOWN_TUNED
            ratio = None
            if shown and isinstance(bound, (int, float)) and isinstance(m["acc_rms"], (int, float)):
                ratio = m["acc_rms"] / bound if bound > 0 else math.inf
            row = row.with_cells(**m, limits=limits_text, ratio_to_bound=ratio, acc_rms_half_dt=None,
                                 active=_names(derived_of(p, "tuned").active or []) if shown else None,
                                 bound_converged=None, bound=h)
            row.shown = shown
            rows.append(row)
        first = points[0]
        status = (doc or {}).get("status") or "missing"
        shown = status == "optimal"
        row = {"point": h, "case": first.case, **first.overrides,
               "scenario": "+".join(dict.fromkeys(p.scenario for p in points)), "controller": "bound",
               "type": "bound", "coordinates": None, "source": "bound", "status": status,
               "limits": limits_text, "acc_rms": bound, "ratio_to_bound": 1.0 if shown else None,
               "acc_rms_half_dt": res.get("acc_rms_half_dt"), "force_peak": res.get("force_peak"),
               "susp_travel_peak": res.get("susp_travel_peak"), "tire_load_rms": res.get("tire_load_rms"),
               "active": _names(res.get("active")) if shown else None, "bound_converged": res.get("converged"), "bound": h,
               "reason": None if shown else ((doc or {}).get("error") or "no stored bound: run the study again")}
        rows.append(Row(row, role="bound", shown=shown))
    return rows


def write_bound_tables(results, folder, formats):
    """The bound table in ``formats``; [] without bounds."""
    return write_table(results, folder, formats, "bound", bound_rows(results), BOUND_COLUMNS)


# ---------------------------------------------------------------------------------------------
# Transmissibility of the stored designs
# ---------------------------------------------------------------------------------------------

def _design(point):
    """(label, stored result block) of a point's shown design, or None."""
    rec = point.record
    res = rec.result
    if rec.mode == "fixed" and rec.status == "simulated":
        return point.controller, res
    if rec.mode == "tuned" and rec.status in SHOWN_TUNED and res and res.gains:
        # the study's controller name, as in every figure; the status only when not optimal
        return point.controller + ("" if rec.status == "optimal" else f" ({rec.status})"), res
    return None


def response_groups(results):
    """Shown designs by car: ordered {(scenario, car mapping as JSON): [(point, label, result)]}."""
    groups = {}
    for p in results.points:
        d = _design(p)
        cfg = p.spec.config or {}
        if d is None or not cfg.get("scenario"):
            continue
        car = dict(cfg["vehicle"], **(cfg["scenario"].get("vehicle") or {}))
        key = (p.scenario, json.dumps(car, sort_keys=True))
        entry = (p, d[0], d[1])
        if all(q.hash != p.hash for q, _, _ in groups.get(key, [])):
            groups.setdefault(key, []).append(entry)
    return groups


def _label(point, label, results):
    over = ", ".join(f"{k}={'none' if v is None else v}" for k, v in point.overrides.items())
    return f"{label} [{over}]" if over else label


def write_responses(results, folder, formats=("json", "csv"), draw=True):
    """response_<scenario>.{png,pdf,json,csv}: |H| from road height of every shown design of each
    scenario's car, the passive car beside, as the run stored them: the data in the table
    ``formats`` json and csv, the figure when ``draw``; returns (paths, notes)."""
    data = [f for f in ("json", "csv") if f in formats]
    if not data and not draw:
        return [], []
    groups = response_groups(results)
    per_scenario = {}
    for scen, _ in groups:
        per_scenario[scen] = per_scenario.get(scen, 0) + 1
    paths, notes, seen = [], [], {}
    for (scen, car), entries in groups.items():
        k = seen[scen] = seen.get(scen, -1) + 1
        stem = f"response_{scen}" + (f"_car{k}" if per_scenario[scen] > 1 else "")
        curves, refused = [], []
        for p, label, _ in entries:
            tr = derived_of(p, "fixed" if p.mode == "fixed" else "tuned").transmissibility
            if tr is None:
                refused.append(label)
                continue
            tr.label = _label(p, label, results)
            curves.append((p, tr))
        if refused:
            notes.append(f"{stem}: not drawn (refused on the car): {', '.join(refused)}")
        if not curves:
            continue
        reference = None
        if not any(tr.controller == "passive" for _, tr in curves):
            reference = derived_of(curves[0][0]).reference.transmissibility
        paths += _write_response_data(results, folder, stem, scen, json.loads(car), curves, reference, data)
        if draw:
            paths += _draw_responses(results, folder, stem, scen, curves, reference)
    return paths, notes


def _draw_responses(results, folder, stem, scen, curves, reference):
    from dobtune.report.figures import FigureSettings
    from dobtune.report.plots import Look, plot_transmissibility

    fs = FigureSettings.of(results.study)  # footer off by default, as in every figure
    # more designs than a panel carries: small multiples, a row per family (or per case)
    keys = [("family", [p.spec.controller_type for p, _ in curves]),
            ("case", [_label(p, "case", results) for p, _ in curves])]
    passive = [i for i, (p, _) in enumerate(curves) if p.mode == "fixed" and p.spec.controller_type == "passive"]
    short = [_short_label(p, tr.label) for p, tr in curves]  # a row's legend beside narrow panels
    return plot_transmissibility([tr for _, tr in curves], folder, stem=stem, reference=reference,
                                 note=results.provenance_text() + f"; stored gains on scenario {scen}'s car",
                                 look=Look(footer=fs.footer, formats=tuple(f for f in fs.formats)), keys=keys,
                                 passive=passive, labels=short)


def _short_label(point, label):
    """A design's legend entry in small multiples: its name and the case's swept values, each
    by its value and unit ('skyhook (unconverged), tire_load_rms 400 N')."""
    return ", ".join(x for x in (label.split(" [", 1)[0], case_text(point.overrides)) if x)


def _write_response_data(results, folder, stem, scen, car, curves, reference, formats):
    entries = ([(None, reference)] if reference is not None else []) + curves
    first = entries[0][1]
    doc = {"scenario": scen, "vehicle": car, **results.provenance, "frequency_hz": list(first.frequency_hz),
           "wheel_hop_hz": first.wheel_hop_hz, "units": first.as_dict()["units"],
           "designs": [{"label": tr.label, "point": p.hash if p is not None else None,
                        "controller": tr.controller, "gains": tr.evaluation.get("gains"),
                        "magnitude": {k: list(v) for k, v in tr.magnitude.items()}} for p, tr in entries]}
    paths = []
    if "json" in formats:
        paths.append(os.path.join(folder, f"{stem}.json"))
        atomic_write(paths[-1], json.dumps(clean(doc), indent=1, allow_nan=False) + "\n")
    if "csv" not in formats:
        return paths
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    outputs = list(first.magnitude)
    header = ["design", "point", "frequency [Hz]"] + [f"{k} [{first.as_dict()['units'][k]}]" for k in outputs]
    w.writerow(header)
    for p, tr in entries:
        for i, f in enumerate(tr.frequency_hz):
            w.writerow([tr.label, p.hash if p is not None else "", repr(float(f))]
                       + [repr(float(tr.magnitude[k][i])) for k in outputs])
    paths.append(os.path.join(folder, f"{stem}.csv"))
    atomic_write(paths[-1], buf.getvalue())
    # the CSV holds nothing but the table (any reader loads it plainly): provenance beside it
    side = {"title": f"Transmissibility from road height, scenario {scen}'s car", **results.provenance,
            "file": os.path.basename(paths[-1]), "header": header, "units": first.as_dict()["units"]}
    paths.append(paths[-1] + ".json")
    atomic_write(paths[-1], json.dumps(clean(side), indent=1, allow_nan=False) + "\n")
    return paths


# ---------------------------------------------------------------------------------------------
# Stationary RMS of every design on the study's random roads
# ---------------------------------------------------------------------------------------------

#: the stationary table's value columns (key, unit, LaTeX header, plain title; None as above)
STATIONARY_COLUMNS = (("road", None, None, None),
                      ("acc_wk_rms", "m/s^2", None, None),
                      ("acc_wk_vs_passive", None, "$a_\\mathrm{w}$ RMS\n/ passive", "acc_wk_rms / passive"),
                      ("acc_rms", "m/s^2", None, None),
                      ("acc_vs_passive", None, "$\\ddot x_s$ RMS\n/ passive", "acc_rms / passive"),
                      ("susp_travel_rms", "m", "$x_s - x_w$ RMS", None), ("tire_load_rms", "N", None, None),
                      ("force_rms", "N", None, None),
                      ("causal_limit", "m/s^2", "causal\nlimit", "causal limit (white road)"),
                      ("preview_floor", "m/s^2", "preview\nfloor", "full-preview floor (band)"))


def _causal_cells(results, point, scenario):
    """The stored causal limit of a stationary tuned point on its own road (docs/causal.md): the
    least RMS of its objective any causal controller reaches on the white road velocity, and the
    full-preview floor on the road's band. Read from ``bounds/``, never computed here."""
    cfg = causal_config(point.spec.config) if point.mode == "tuned" else None
    if cfg is None or point.scenario != scenario["name"]:
        return {}
    res = (read_bound(results.directory, bound_hash(cfg)) or {}).get("result") or {}
    return {"causal_limit": res.get(cfg["objective"]),
            "preview_floor": (res.get("preview_band") or {}).get(cfg["objective"])}


def stationary_rows(results):
    """Every shown design (fixed, tuned, robust) on every iso8608 road of the study, its exact
    stationary RMS values from the road's PSD as the run stored them
    (:func:`~dobtune.analysis.frequency.stationary_metrics`), and the passive car on the same road
    and car first; [] when the study has no random road."""
    study = results.study
    roads = [sc for sc in study.get("scenarios") or [] if (sc.get("road") or {}).get("type") == "iso8608"]
    designs = []
    for p in results.points:
        d = _design(p)
        rec = p.record
        if d is None and rec.mode == "robust" and rec.status in SHOWN_TUNED and rec.result and rec.result.gains:
            d = (f"{p.controller} (tuned)", rec.result)
        if d is not None and all(q.hash != p.hash for q, _, _ in designs):
            designs.append((p, d[0], d[1]))
    rows = []
    if not roads or not designs:
        return rows
    reference = derived_of(designs[0][0]).reference.stationary or {}
    for sc in roads:
        passive = reference[sc["name"]]
        common = {"road": sc["name"], "type": None, "coordinates": None, "reason": None}
        rows.append(Row(dict(common, point=None, case=None, scenario="-", controller="passive (reference)",
                             type="passive", source="reference", status="stationary",
                             acc_vs_passive=1.0, acc_wk_vs_passive=1.0, **passive), role="reference"))
        for p, label, res in designs:
            m = (derived_of(p, "fixed" if p.mode == "fixed" else "tuned").stationary or {}).get(sc["name"])
            # named as in every table (a robust point like a tuned one)
            role = "fixed" if p.mode == "fixed" else "tuned"
            cells = dict(common, **design_fields(p, role, p.status, res.coordinates),
                         status="stationary" if m else "refused",
                         reason=None if m else "unstable or over the gain cap on this car")
            if m:
                cells.update(m, acc_vs_passive=m["acc_rms"] / passive["acc_rms"],
                             acc_wk_vs_passive=m["acc_wk_rms"] / passive["acc_wk_rms"])
                cells.update(_causal_cells(results, p, sc))
            rows.append(Row(cells, role=role, shown=m is not None))
    return rows


def write_table(results, folder, formats, name, rows, spec, settings=None):
    """Table ``name`` in ``formats`` (the report's table writers): key columns, then ``spec``."""
    from dobtune.report.tables import _WRITERS, Table, TableSettings, make_column, key_columns

    if not rows:
        return []
    cols = key_columns(results) + [make_column(k, unit, tex, numeric=unit is not None or k.startswith("ratio") or "_vs_" in k,
                                        metric=k not in ("limits", "road"), title=title,
                                        keyed="L" if k == "limits" else "")
                                   for k, unit, tex, title in spec]
    settings = settings or TableSettings.from_study(results.study,
                                                    os.path.join(results.directory, "study.resolved.yaml"))
    if settings.designs is not None:
        rows = [r for r in rows if r.get("controller") in settings.designs or r.role in ("bound", "reference")]
    table = Table(name, cols, rows, results, settings)
    paths = []
    for fmt in formats:
        ext, writer = _WRITERS[fmt]
        written = writer(os.path.join(folder, f"{name}.{ext}"), table)
        paths += written if isinstance(written, list) else [written]
    return paths


def write_benchmark(results, folder, formats, figures=("response",)):
    """The bound and stationary tables in the table ``formats``, the transmissibility data (json,
    csv) and figure (when ``figures`` has ``response``); returns (paths, notes for the README)."""
    paths = write_bound_tables(results, folder, formats)
    paths += write_table(results, folder, formats, "stationary", stationary_rows(results), STATIONARY_COLUMNS)
    notes = []
    settings = analysis_settings(results.study)
    if settings["bound"] and not settings["bound_random_roads"]:
        iso = sorted({p.scenario for p in results.points if p.mode == "tuned"
                      and ((p.spec.config or {}).get("scenario") or {}).get("road", {}).get("type") == "iso8608"})
        if iso:
            notes.append("bound on " + ", ".join(iso) + " (iso8608 roads; analysis.bound_random_roads gives "
                         "the bound of the seeded realisation)")
    rpaths, rnotes = write_responses(results, folder, formats, "response" in figures)
    return paths + rpaths, notes + rnotes


__all__ = ["BOUND_DIR", "bound_groups", "bound_rows", "stationary_rows", "write_benchmark", "write_bound_tables",
           "write_responses", "write_table"]
