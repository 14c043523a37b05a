"""The transmissibility of a design (|H| from road height per output) as a data object: what
:func:`dobtune.analysis.frequency.transmissibility` computes, what a study run stores and what a
report draws (numpy only, so a reader of stored results needs no CasADi)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: transmissibility outputs (signal names of ClosedLoop), per metre of road height:
#: body acceleration (m/s^2/m), Wk-weighted acceleration (m/s^2/m), suspension travel (m/m),
#: dynamic tire load (N/m), actuator force (N/m)
OUTPUTS = ("acc", "acc_wk", "travel", "tire_load", "force")
#: the unit of each output's magnitude
UNITS = {"acc": "m/s^2 per m", "acc_wk": "m/s^2 per m", "travel": "m per m", "tire_load": "N per m",
         "force": "N per m"}


@dataclass
class Transmissibility:
    """|H| from road height to each output at ``frequency_hz``, and where it came from.

    Attributes
    ----------
    frequency_hz : ndarray
    magnitude : dict output -> ndarray, per metre of road height (units in :data:`UNITS`)
    label, controller : str
    evaluation : dict
        The design's description (the `simulate --json` fields without metrics).
    wheel_hop_hz : float
    """

    frequency_hz: np.ndarray
    magnitude: dict
    label: str
    controller: str
    evaluation: dict = field(default_factory=dict)
    wheel_hop_hz: float = float("nan")

    def as_dict(self):
        """The `dobtune response --json` object of one design (a contract: extend, never rename)."""
        out = dict(self.evaluation)
        out.update({"frequency_hz": [float(v) for v in self.frequency_hz],
                    "magnitude": {k: [float(v) for v in m] for k, m in self.magnitude.items()},
                    "wheel_hop_hz": self.wheel_hop_hz, "units": dict(UNITS)})
        return out

    def to_dict(self):
        """The stored form (a study's point file): :meth:`as_dict` plus the label and controller."""
        return dict(self.as_dict(), label=self.label, controller=self.controller)

    @classmethod
    def from_dict(cls, d):
        """The transmissibility :meth:`to_dict` stored (None stays None)."""
        if d is None:
            return None
        known = ("frequency_hz", "magnitude", "wheel_hop_hz", "units", "label")
        return cls(np.asarray(d["frequency_hz"], dtype=float),
                   {k: np.asarray(v, dtype=float) for k, v in d["magnitude"].items()}, d["label"],
                   d["controller"], {k: v for k, v in d.items() if k not in known}, float(d["wheel_hop_hz"]))
