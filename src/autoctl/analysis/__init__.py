"""Plant analysis tools: probes, gains, interaction measures, settling, linearization, SIMC."""

from .interaction import niederlinski_index, relative_gain_array, rga_pairing
from .linear import LinearModel, linearize
from .probes import GainProbe, ProbeSettings, closed_loop_step_probe, held_step_response, step_gain_matrix
from .settling import SettlingEvent, measure_settling_time, settling_time

__all__ = [
    "GainProbe", "LinearModel", "ProbeSettings", "SettlingEvent", "closed_loop_step_probe", "held_step_response",
    "linearize", "measure_settling_time", "niederlinski_index", "relative_gain_array", "rga_pairing",
    "settling_time", "step_gain_matrix",
]
