"""The 44 Step-I benchmark scenarios of DAMADICS (DABLib help file, Table 29).

Each scenario is one fault in one mode under the DGen inputs, with the
benchmark's time zones (spec §3.3): set-up zone 0..t_on = 300 s, fault from
t_from = 900 s, horizon t_hor = t_from + t_fd + 600 s, where the fault
development time t_fd is 0 for abrupt faults and 900 / 3600 / 84000 s for
the incipient ones (so t_hor = 1500, 2400, 5100 or 85500 s). Incipient
faults ramp over DGen's development times (900, 3600 or 86400 s), so a
"long" fault reaches only 0.979 at its horizon, as in DABLib.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from nnfdi.damadics.faults import FAULTS, MODE_STRENGTH, FaultProfile, FaultSpecError

__all__ = ["SCENARIOS", "Scenario", "get_scenario", "scenario_table"]

T_ON_S = 300.0
T_FROM_S = 900.0
T_OVERLAP_S = 600.0
# PICalc's fault development time t_fd for each DGen ramp time.
_T_FD = {0.0: 0.0, 900.0: 900.0, 3600.0: 3600.0, 86400.0: 84000.0}


@dataclass(frozen=True)
class Scenario:
    """One benchmark scenario.

    Attributes
    ----------
    number : int
        1..44, in the order of the catalogue.
    id : str
        ``"f1-abrupt-small"``, ``"f13-incipient"``, ...
    fault : str
        ``"f1"`` .. ``"f19"``.
    mode : str
        ``"abrupt-small"``, ``"abrupt-medium"``, ``"abrupt-big"`` or ``"incipient"``.
    strength : float
        Maximal strength MFS (0.25 / 0.5 / 0.75 / 1.0).
    direction : int
        DGen direction (-1 for f12, f14, f19).
    ramp_s : float
        DGen development time (0 for abrupt modes) [s].
    t_on_s, t_from_s, t_hor_s : float
        Benchmark time zones [s]; the record covers 0 .. t_hor - 1.
    """

    number: int
    id: str
    fault: str
    mode: str
    strength: float
    direction: int
    ramp_s: float
    t_on_s: float
    t_from_s: float
    t_hor_s: float

    @property
    def duration_s(self) -> float:
        """Length of the record [s]: samples t = 0 .. t_hor - 1."""
        return self.t_hor_s

    @property
    def profile(self) -> FaultProfile:
        """The scenario's fault profile."""
        return FaultProfile(
            fault=self.fault,
            strength=self.strength,
            onset_s=self.t_from_s,
            ramp_s=self.ramp_s,
            direction=self.direction,
        )


def _build() -> dict[str, Scenario]:
    rows = []
    # Abrupt scenarios first (faults in numerical order, small to big), then incipient.
    for info in FAULTS.values():
        for mode in info.abrupt_modes:
            rows.append((info, mode, 0.0))
    for info in FAULTS.values():
        if info.incipient_ramp_s:
            rows.append((info, "incipient", info.incipient_ramp_s))
    out = {}
    for number, (info, mode, ramp) in enumerate(rows, start=1):
        t_hor = T_FROM_S + _T_FD[ramp] + T_OVERLAP_S
        sc = Scenario(
            number=number,
            id=f"{info.label}-{mode}",
            fault=info.label,
            mode=mode,
            strength=MODE_STRENGTH[mode],
            direction=info.direction,
            ramp_s=ramp,
            t_on_s=T_ON_S,
            t_from_s=T_FROM_S,
            t_hor_s=t_hor,
        )
        out[sc.id] = sc
    return out


SCENARIOS: dict[str, Scenario] = _build()
"""The 44 Step-I scenarios keyed by id (insertion order = ``number``)."""


def get_scenario(key: str | int) -> Scenario:
    """Look a scenario up by id (``"f7-abrupt-big"``) or number (1..44)."""
    if isinstance(key, int) or (isinstance(key, str) and key.strip().isdigit()):
        number = int(key)
        for sc in SCENARIOS.values():
            if sc.number == number:
                return sc
        raise FaultSpecError(f"no scenario number {number}: expected 1..{len(SCENARIOS)}")
    key = str(key).strip().lower()
    if key in SCENARIOS:
        return SCENARIOS[key]
    raise FaultSpecError(
        f"unknown scenario {key!r}: expected a number 1..{len(SCENARIOS)} or an id such as "
        "'f7-abrupt-big' (see `nnfdi scenarios`)"
    )


def scenario_table() -> pd.DataFrame:
    """The catalogue as a DataFrame, one row per scenario."""
    return pd.DataFrame(
        [
            {
                "number": s.number,
                "id": s.id,
                "fault": s.fault,
                "description": FAULTS[s.fault].description,
                "mode": s.mode,
                "strength": s.strength * s.direction,
                "ramp_s": s.ramp_s,
                "t_on_s": s.t_on_s,
                "t_from_s": s.t_from_s,
                "t_hor_s": s.t_hor_s,
            }
            for s in SCENARIOS.values()
        ]
    )
