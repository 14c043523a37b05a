"""The building blocks of the study schema (:mod:`dobtune.study.schema`): the node constructors,
the error a study file raises, and the nodes of what the report writes and shows (outputs, report,
analysis), which a reader of stored results validates without the core's dataclasses."""
from __future__ import annotations

import dataclasses
import json

from dobtune.errors import InputError
from dobtune.errors import did_you_mean as _errors_did_you_mean

TABLE_FORMATS = ("csv", "markdown", "latex", "json")
FIGURES = ("responses", "force", "disturbance", "sweep", "pareto", "response", "tradeoff", "front")
#: time traces the responses figure can draw (report.figures.traces)
FIGURE_TRACES = ("road", "acc", "acc_wk", "body", "travel", "wheel", "tire_load")
FIGURE_FORMATS = ("png", "pdf", "svg")


class StudyError(InputError):
    """One or more problems in a study file; ``problems`` lists them, one line each."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))

    def _format(self):
        return "\n".join(getattr(self, "problems", []) or [self.detail or "invalid study"])


def num(desc, default=None, positive=True, minimum=None, allow_inf=False, integer=False, required=False,
        maximum=None):
    return {"kind": "integer" if integer else "number", "desc": desc, "default": default,
            "positive": positive, "minimum": minimum, "allow_inf": allow_inf, "required": required,
            "maximum": maximum}


def string(desc, default=None, enum=None, required=False, pattern=None):
    return {"kind": "string", "desc": desc, "default": default, "enum": enum, "required": required,
            "pattern": pattern}


def field_node(cls, name, desc, kind="number", **checks):
    """The schema node of setting ``name`` of dataclass ``cls``: its default comes from the field
    (one source), its description from the field's metadata (``dobtune.fields.param``) when
    declared, else ``desc``. ``kind``: number | integer | string | bool; ``checks``: _num/_str's."""
    f = next(x for x in dataclasses.fields(cls) if x.name == name)
    default = f.default if f.default is not dataclasses.MISSING else None
    meta = f.metadata.get("dobtune") or {}
    if meta.get("doc"):
        desc = meta["doc"] + (f", {meta['unit']}" if meta.get("unit") else "")
    if kind == "bool":
        return boolean(desc, default)
    if kind == "string":
        return string(desc, default=default, **checks)
    return num(desc, default=default, integer=kind == "integer", **checks)


def road_fields(cls, nodes):
    """A road type's fields, in the dataclass's order: ``nodes`` {field: (desc, kind, checks)}."""
    def node(name, desc, kind="number", checks=None):
        return field_node(cls, name, desc, kind, **(checks or {}))

    return {f.name: node(f.name, *nodes[f.name]) for f in dataclasses.fields(cls) if f.name in nodes}


def boolean(desc, default):
    return {"kind": "bool", "desc": desc, "default": default}


def mapping(desc, fields, required=False, default=None):
    return {"kind": "mapping", "desc": desc, "fields": fields, "required": required, "default": default}


def listing(desc, item, required=False, default=None, min_items=0):
    return {"kind": "list", "desc": desc, "item": item, "required": required, "default": default,
            "min_items": min_items}


def numlist(desc, n, allow_inf=False):
    return {"kind": "numlist", "desc": desc, "n": n, "allow_inf": allow_inf}


def dict_of(desc, value, keys):
    return {"kind": "dict_of", "desc": desc, "value": value, "keys": keys}


OUTPUTS = mapping("What the report writes", {
    "tables": {"kind": "enumlist", "desc": "table formats", "enum": TABLE_FORMATS,
               "default": list(TABLE_FORMATS)},
    "figures": {"kind": "enumlist", "desc": "figures", "enum": FIGURES, "default": list(FIGURES)},
})

#: the report's tables (``report.tables.columns`` has one key per table)
REPORT_TABLE_NAMES = ("decision", "gains", "metrics", "comparison", "robust")
LATEX_FONTS = ("auto", "normalsize", "small", "footnotesize")

REPORT_TABLES = mapping("Which columns, designs and digits the report's tables show, and their LaTeX layout", {
    "columns": dict_of("the columns of a table, in order (names as in its JSON file, or one preset: [decision] or [all]; absent: all)",
                        listing("column names", string("column name")), REPORT_TABLE_NAMES),
    "digits": num("significant digits of the numbers in Markdown and LaTeX (CSV and JSON keep "
                   "full precision)", default=4, integer=True, minimum=1),
    "designs": listing("the controllers whose rows the tables show (absent: all)", string("controller name"),
                     default=None),
    "latex": mapping("LaTeX layout (booktabs, never shrunk)", {
        "width": string("the width a table must fit: column (\\columnwidth), page (\\textwidth, table*), "
                      "or auto (column when it fits, else page)", default="auto",
                      enum=("auto", "column", "page")),
        "layout": string("a table wider than its width: split (several tables, each repeating the "
                       "design's name), transpose (designs as columns, split if still too wide) or "
                       "auto (whichever needs fewer tables)", default="auto",
                       enum=("auto", "split", "transpose")),
        "font": string("font size of the tables: normalsize (10 pt in a 10 pt class, sub- and "
                     "superscripts 7 pt), small (9 pt), footnotesize (8 pt; their scripts are 6 pt) or "
                     "auto (normalsize; the decision table the largest size, then abbreviated heads, "
                     "that keeps all its columns in each part)",
                     default="auto", enum=LATEX_FONTS),
    }),
})


ANALYSIS = mapping("Analyses run beside the points (dobtune.study.bounds) and shown in the report", {
    "bound": boolean("compute the physical limit for the limits of every tuned point and show each "
                   "tuned design beside it", True),
    "bound_random_roads": boolean("also on iso8608 roads (the bound of the seeded realisation)", False),
})

REPORT_FIGURES = mapping("How the report draws its figures", {
    "window": {"kind": "window", "desc": "time axis of the time histories: auto (from the road's first "
               "event, less a margin, to when the responses settle) or [t0, t1] in s", "default": "auto"},
    "traces": {"kind": "enumlist", "desc": "panels of the responses figure", "enum": FIGURE_TRACES,
               "default": ["acc", "body", "travel", "wheel"]},
    "footer": boolean("print the provenance line under each figure (it is always in the files' metadata)",
                    False),
    "size": string("figure width: one column (3.5 in) or two columns (7.2 in)", default="two",
                 enum=("one", "two")),
    "formats": {"kind": "enumlist", "desc": "file formats of each figure", "enum": FIGURE_FORMATS,
                "default": ["png", "pdf"]},
    "overlay": boolean("a sweep's cases overlaid: one figure per signal and scenario, a panel per design, "
                     "a line per case (overlay_<scenario>_<signal>)", False),
})
REPORT = mapping("What the report shows: its tables and figures", {"tables": REPORT_TABLES,
                                                                  "figures": REPORT_FIGURES})



def show(v):
    """A value as a study error quotes it (at most 60 characters)."""
    text = repr(v) if not isinstance(v, (dict, list)) else json.dumps(v, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def did_you_mean(word, options):
    """`` (did you mean 'x'?)`` for the closest of ``options``, or '' (dobtune.errors.did_you_mean)."""
    return _errors_did_you_mean(word, options)


def suggest(word, options):
    """``did you mean 'x'?`` for the closest of ``options``, or None."""
    text = did_you_mean(word, options).strip()
    return text[1:-1] if text else None