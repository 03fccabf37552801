"""The paper's initial controller for the gas preheater, written by hand.

Decentralized PI (Kp = 1, Ki = 1e-3 per loop), pressure on the outlet flow (reverse acting),
temperature on the heat input, and the paper's two static feedforward rules. The template backend
generates the same spec from probes; benchmarks and simulation tests use this one directly.
"""

from autoctl.controller import ControllerSpec


def paper_controller_spec(*, pressure_sign: int = -1, anti_windup: str = "clamping", **anti_windup_options) -> ControllerSpec:
    """The paper's initial PI with its feedforward; ``anti_windup`` and its options as in ControllerSpec."""
    return ControllerSpec(
        loops=[{"cv": "P", "mv": "m_out", "sign": pressure_sign}, {"cv": "T", "mv": "Q", "sign": 1}],
        parameters=[
            {"name": "Kp_P", "loop": 0, "kind": "kp", "initial": 1.0, "lower": 0.01, "upper": 100},
            {"name": "Ki_P", "loop": 0, "kind": "ki", "initial": 0.001, "lower": 1e-6, "upper": 10},
            {"name": "Kp_T", "loop": 1, "kind": "kp", "initial": 1.0, "lower": 0.01, "upper": 100},
            {"name": "Ki_T", "loop": 1, "kind": "ki", "initial": 0.001, "lower": 1e-6, "upper": 10},
        ],
        feedforward=[
            {"mv": "m_out", "expression": "m_in"},
            {"mv": "Q", "expression": "Q_nom + m_in*c_p*(T_nom - T_in) - m_in_nom*c_p*(T_nom - T_in_nom)"},
        ],
        anti_windup={"kind": anti_windup, **anti_windup_options},
    )
