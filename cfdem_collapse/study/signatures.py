"""J19's regime signatures, member by member and across regimes at one resolution (J19 sections 4.2-4.4).

Per member (study.csv's metrics): which partial energy peaks higher (J19 Fig. 8: E_kx^p > E_ky^p in the
free-fall and inertial regimes, E_ky^p > E_kx^p in the viscous one) and the arrest time in its regime's
time unit (J19: ~3.5 t_F dry, ~2.5 t_I inertial). Across regimes, for members that share the resolution,
grain size and Young's modulus: the peak E_kx^p/E_0 of each immersed regime over the free-fall one's (J19
Fig. 8: about one half for the inertial regime).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from cfdem_collapse.scene.scaling import Regime
from cfdem_collapse.study.folder import MemberState, State

#: J19's signatures: the partial energy that peaks higher, and the arrest time (regime time units; None:
#: J19 gives none).
EXPECTED = {
    Regime.FREE_FALL: ("Ekx_p", 3.5),
    Regime.INERTIAL: ("Ekx_p", 2.5),
    Regime.VISCOUS: ("Eky_p", None),
}


def signatures(table: pd.DataFrame, states: list[MemberState]) -> pd.DataFrame:
    """One row per finished member: regime, h_i/d_p, d_p, E, the higher peak (J19's and ours), arrest times,
    and peak_Ekx_p over the free-fall member's of the same h_i/d_p, d_p and E (NaN where there is none)."""
    rows = []
    metrics = table.set_index("id")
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
            "J19_higher_peak": expected_peak, "t_arrest": m["t_arrest"], "J19_t_arrest": expected_arrest,
        })  # fmt: skip
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    key = ["resolution", "d_p", "youngs_modulus"]
    dry = out[out["regime"] == Regime.FREE_FALL.value].set_index(key)["peak_Ekx_p"]
    out["Ekx_peak_over_free_fall"] = [
        row.peak_Ekx_p / dry[k] if (k := (row.resolution, row.d_p, row.youngs_modulus)) in dry.index else float("nan")
        for row in out.itertuples()
    ]
    return out


def analyze(study: Path, table: pd.DataFrame, states: list[MemberState]) -> list[Path]:
    """signatures.csv, when some member has finished."""
    out = signatures(table, states)
    if out.empty:
        return []
    out.to_csv(study / "signatures.csv", index=False)
    return [study / "signatures.csv"]
