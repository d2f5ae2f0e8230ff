"""Published numbers printed beside ours, labelled as published; transcribed from the sources named here.

MeSA-DRL paper (``/work/shared/paper/MeSA-DRL.tex`` §IV-B): Table I (grouped-human scenario, ten humans)
and Table II (fifteen humans), 500 test cases each. As printed there SR + CR + TO exceeds 1 in every row
(e.g. MeSA 0.99 + 0.01 + 0.16), so TO cannot be a share of the same 500 episodes; we copy the numbers
as they are. The paper gives no circle-crossing numbers.

CrowdNav's published SARL (Chen et al. 2019) is *not* printed: none of the sources available to this
project contain that table, and a figure that cannot be checked against its source is left out.
"""

from __future__ import annotations

_PAPER = "MeSA-DRL paper (published), Table {t}; NT [s], PL [m] over successes; SR+CR+TO > 1 as printed"


def _rows(values: dict[str, tuple[float, float, float, float, float, float]]) -> dict[str, dict[str, float]]:
    # paper column order: SR, CR, NT, TO, PL, AR
    return {
        k: {"sr": v[0], "cr": v[1], "nt_s": v[2], "to": v[3], "pl_m": v[4], "ar": v[5]}
        for k, v in values.items()
    }


PUBLISHED: dict[str, dict] = {
    "grouped-10": {
        "source": _PAPER.format(t="I (ten humans)"),
        "labels": {
            "cadrl": "CADRL",
            "lstm_rl": "LSTM-RL",
            "sarl": "SARL",
            "cam_rl": "CAM-RL",
            "mesa": "MeSA",
        },
        "rows": _rows(
            {
                "cadrl": (0.80, 0.09, 24.31, 0.23, 22.17, 0.8004),
                "lstm_rl": (0.96, 0.03, 21.18, 0.23, 21.51, 1.0404),
                "sarl": (0.97, 0.03, 19.73, 0.22, 19.74, 1.3325),
                "cam_rl": (0.93, 0.04, 22.51, 0.19, 21.78, 1.0034),
                "mesa": (0.99, 0.01, 18.15, 0.16, 18.56, 1.4529),
            }
        ),
    },
    "grouped-15": {
        "source": _PAPER.format(t="II (fifteen humans)"),
        "labels": {
            "cadrl": "CADRL",
            "lstm_rl": "LSTM-RL",
            "sarl": "SARL",
            "cam_rl": "CAM-RL",
            "mesa": "MeSA",
        },
        "rows": _rows(
            {
                "cadrl": (0.90, 0.05, 20.06, 0.25, 23.01, 1.0021),
                "lstm_rl": (0.95, 0.04, 22.15, 0.17, 22.95, 1.1201),
                "sarl": (0.96, 0.03, 21.28, 0.26, 21.35, 1.2025),
                "cam_rl": (0.81, 0.07, 21.71, 0.23, 24.05, 0.9844),
                "mesa": (0.99, 0.01, 18.87, 0.17, 19.69, 1.4119),
            }
        ),
    },
}

# Paper Table III (Mann-Whitney U, MeSA vs baselines), for the report's side note: metric -> (U, p, RBC, CLES)
PAPER_TABLE_III = {
    "Success Rate": (2.0, 0.04419, 0.08, 0.92),
    "Collision Rate": (7.0, 2.30506e-34, 0.28, 0.72),
    "Average Navigation Time": (4.0, 1.97317e-09, 0.16, 0.84),
    "Timeout": (8.0, 7.17994e-46, 0.32, 0.68),
    "Total Reward": (2.0, 0.04550, 0.08, 0.92),
}
