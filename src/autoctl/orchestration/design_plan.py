"""How a design's options resolve into what each stage uses: the control interval, the RK4 substeps,
the options the strategies see, the sandbox's limits and the tuning box.

Each value comes from one place, in this order: a design option the user set
(``DesignConfig.model_fields_set``), then the design policy (:mod:`.design_policy`: a design with
goals needs a finer control interval, a longer probe window, a wider box), then the preset's time
plan (:mod:`.time_plan`, from the plant or the paper). The stages (:mod:`.stages`) call these; a
notebook can call them too, to see what a design would use before it runs.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from ..generation.sandbox import SandboxLimits
from ..strategies.base import DesignOptions
from ..tuning.box import PAPER_KI_FACTORS, PAPER_KP_FACTORS
from .config import DesignConfig

if TYPE_CHECKING:
    from ..tuning import ParameterBox

#: ``loaded`` below is the load stage's :class:`~.stages.Loaded` (plant, plan, policy), typed loosely
#: here so that this module does not import the stages that import it.
Loaded = Any


def control_interval(config: DesignConfig, loaded: Loaded | None = None) -> float:
    """The control interval: the preset's (from the plant, or the paper's 0.25, unless set), made finer where
    a settling goal needs it."""
    if loaded is None:
        return config.dt_control_s if config.dt_control_s is not None else DesignOptions.dt_control_s
    base = float(loaded.plan.time_scales.dt_control)
    if "dt_control_s" in config.model_fields_set:
        return base
    return loaded.policy.control_interval(loaded.plant, base)


def rk4_substeps(config: DesignConfig, loaded: Loaded) -> int:
    """The time plan's RK4 substeps, or, where goals made the control interval longer and the plant set
    the substeps, the plant's rule for the interval actually used (:func:`analysis.timescales.rk4_substeps_for`)."""
    ts = loaded.plan.time_scales
    dt = control_interval(config, loaded)
    if dt <= float(ts.dt_control) or ts.sources.get("rk4_substeps") != "plant" or loaded.plan.dynamics is None:
        return int(ts.rk4_substeps)
    from ..analysis.timescales import rk4_substeps_for

    return rk4_substeps_for(loaded.plan.dynamics, dt)


def design_options(config: DesignConfig, loaded: Loaded | None = None) -> DesignOptions:
    """The choices the strategies see, from the design's configuration and the preset's time plan."""
    if loaded is None:
        return DesignOptions(preset=config.preset, anti_windup=config.anti_windup,
                             dt_control_s=control_interval(config))
    plan, ts = loaded.plan, loaded.plan.time_scales
    max_horizon = float(ts.settling_max_horizon)
    if config.max_horizon is None and "max_horizon" not in (getattr(loaded.plant, "control", None) or {}):
        max_horizon = loaded.policy.settling_probe_horizon(loaded.plant, max_horizon)
    dt = control_interval(config, loaded)

    def on_grid(window: float) -> float:  # the plan's windows, on a coarser goal control interval's grid
        return window if dt <= float(ts.dt_control) else round(math.ceil(window / dt - 1e-9) * dt, 12)

    return DesignOptions(
        preset=config.preset, anti_windup=config.anti_windup, dt_control_s=dt,
        rk4_substeps=rk4_substeps(config, loaded), probe_max_horizon_s=on_grid(float(ts.probe_horizon)),
        settling_band_fraction=plan.settling_band, settling_initial_horizon_s=on_grid(float(ts.settling_initial_horizon)),
        settling_max_horizon_s=on_grid(max_horizon), settling_rule=plan.settling_rule,
        t_block_factor=plan.t_block_factor,
    )


def sandbox_limits(config: DesignConfig) -> SandboxLimits:
    """The limits every sandboxed job of the design runs under."""
    return SandboxLimits(timeout_s=config.sandbox_timeout_s, require_full_isolation=not config.allow_weak_sandbox)


def tuning_box(spec, *, kp_factors=PAPER_KP_FACTORS, ki_factors=PAPER_KI_FACTORS) -> ParameterBox:
    """The paper's local box around ``spec``'s initial gains, clipped to its global ranges."""
    from ..tuning import local_box

    kinds = [p.kind for p in spec.parameters]
    # Each law says which factors bound a gain of its own kind (a PID's Kd: the Kp factors, both scale
    # the loop's gain); only kinds the spec uses, so PI boxes stay as they were.
    factors = {"kp": kp_factors, "ki": ki_factors}
    other = {g.kind: factors[g.box_factors] for law in spec.laws for g in law.parameters
             if g.kind in kinds and g.kind not in factors} or None
    return local_box(spec.theta_initial, kinds, spec.theta_lower, spec.theta_upper,
                     spec.parameter_names, kp_factors=kp_factors, ki_factors=ki_factors, other_factors=other)
