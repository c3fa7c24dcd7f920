"""J19's regime signatures, member by member and across regimes at one resolution (J19 sections 4.2-4.4).

Per member (study.csv's metrics): which partial energy peaks higher (J19 Fig. 8: E_kx^p > E_ky^p in the
free-fall and inertial regimes, E_ky^p > E_kx^p in the viscous one) and the arrest time in its regime's
time unit (J19: ~3.5 t_F dry, ~2.5 t_I inertial), with t_95 (95% of the final travel: metrics.travel_time).
Across regimes, where the study varies `regime`: each member's peak E_kx^p/E_0 over that of its free-fall
partner, the member with the same values of every other axis (J19 Fig. 8: about one half for the inertial
regime).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd

from cfdem_collapse.files import replacing
from cfdem_collapse.scene.scaling import Regime
from cfdem_collapse.study.folder import MemberState, State

__all__ = ["EXPECTED", "analyze", "signatures"]

#: J19's signatures: the partial energy that peaks higher, and the arrest time (regime time units; None:
#: J19 gives none).
EXPECTED = {
    Regime.FREE_FALL: ("Ekx_p", 3.5),
    Regime.INERTIAL: ("Ekx_p", 2.5),
    Regime.VISCOUS: ("Eky_p", None),
}


def _partner(values: dict[str, Any]) -> str:
    """A key of the member's values with the regime set to free-fall (the member it is compared with)."""
    return repr(sorted({**values, "regime": Regime.FREE_FALL.value}.items()))


def signatures(table: pd.DataFrame, states: list[MemberState]) -> pd.DataFrame:
    """One row per finished member: regime, h_i/d_p, d_p, E, the higher peak (J19's and ours), arrest times,
    and peak_Ekx_p over its free-fall partner's (NaN where the study does not vary the regime)."""
    rows = []
    metrics = table.set_index("id")
    dry = {
        _partner(s.member.values): metrics.loc[s.member.id, "peak_Ekx_p"]
        for s in states
        if s.state is State.FINISHED and s.member.values.get("regime") == Regime.FREE_FALL.value
    }
    for s in states:
        scene = s.member.scene
        if s.state is not State.FINISHED or scene is None:
            continue
        m = metrics.loc[s.member.id]
        expected_peak, expected_arrest = EXPECTED[scene.regime]
        rows.append({
            "id": s.member.id, "regime": scene.regime.value, "resolution": round(scene.column.h_i),
            "d_p": scene.d_p, "youngs_modulus": scene.particles.youngs_modulus,
            "peak_Ekx_p": m["peak_Ekx_p"], "peak_Eky_p": m["peak_Eky_p"],
            "higher_peak": "Ekx_p" if m["peak_Ekx_p"] > m["peak_Eky_p"] else "Eky_p",
            "J19_higher_peak": expected_peak, "t_arrest": m["t_arrest"], "t_95": m["t_95"],
            "J19_t_arrest": expected_arrest,
            "Ekx_peak_over_free_fall": m["peak_Ekx_p"] / dry.get(_partner(s.member.values), math.nan)
            if "regime" in s.member.values else math.nan,
        })  # fmt: skip
    return pd.DataFrame(rows)


def analyze(study: Path, table: pd.DataFrame, states: list[MemberState]) -> list[Path]:
    """signatures.csv, when some member has finished."""
    out = signatures(table, states)
    if out.empty:
        return []
    with replacing(study / "signatures.csv") as temporary:
        out.to_csv(temporary, index=False)
    return [study / "signatures.csv"]
