"""The plant as the stages use it: which CVs get loops, and the plant as data for prompts, evidence and report.

* :func:`controlled_cvs_chosen`: with more controlled CVs than MVs and none marked monitored, the
  CVs to control chosen from the linearization (output selection), the choice recorded in the
  contract's ``control``;
* :func:`plant_description`: the plant as prompts and the evidence describe it (JSON data);
* :func:`signal_info`: every channel's unit, description and normalized range, as the report shows them.
"""

from __future__ import annotations

import dataclasses

from ..errors import UserInputError
from ..evidence.record import SignalInfo
from ..plant.contract import PlantContract

__all__ = ["controlled_cvs_chosen", "plant_description", "signal_info"]


def controlled_cvs_chosen(contract: PlantContract) -> PlantContract:
    """With more controlled CVs than MVs and none marked monitored: choose the CVs to control from the
    linearization (:func:`autoctl.analysis.input_selection.select_outputs`), the choice recorded."""

    if len(contract.controlled_cvs) <= contract.n_mvs:
        return contract
    from ..analysis.input_selection import select_outputs
    from ..analysis.timescales import analyze_dynamics, linear_gain_matrices
    from ..errors import DesignError

    cvs, mvs = list(contract.controlled_cvs), [m.name for m in contract.mvs]
    rows = [k for k, c in enumerate(contract.cvs) if c.name in cvs]
    try:
        gains = linear_gain_matrices(analyze_dynamics(contract))["G_u"][rows, :]
        choice = select_outputs(gains, cvs, mvs)
    except (ValueError, DesignError) as exc:
        raise UserInputError("cvs", f"{len(cvs)} controlled CVs but {len(mvs)} MVs, and no set of {len(mvs)} CVs "
                             f"can be controlled independently ({exc}).",
                             "list the CVs to leave uncontrolled in MODEL_METADATA.control.monitored_cvs.") from None
    monitored = list(contract.control.get("monitored_cvs") or ()) + choice["monitored"]
    control = dict(contract.control) | {"monitored_cvs": monitored, "output_selection": choice["reason"]}
    return dataclasses.replace(contract, control=control)


def plant_description(plant: PlantContract) -> dict:
    """The plant as prompts and the evidence describe it (JSON data)."""
    return {
        "name": plant.name,
        "description": plant.description,
        "time_unit": plant.time_unit,
        "states": [{"name": s.name, "unit": s.unit, "scale": s.scale, "nominal": s.nominal,
                    "lower": s.lower, "upper": s.upper} for s in plant.states],
        "channels": {c.name: {"role": c.role, "unit": c.unit, "nominal": c.nominal, "lower": c.lower,
                              "upper": c.upper, "normalization": c.normalization.to_dict(),
                              "description": c.description} | ({} if c.measured else {"measured": False})
                     for c in plant.channels},
        "constants": dict(plant.constants),
        # Measured outputs with no loop of their own (monitored CVs), which an inner cascade loop may read.
        **({"secondary_measurements": {m.name: {"unit": m.unit, "nominal": m.nominal,
                                                "normalization": m.normalization.to_dict(),
                                                "description": m.description} for m in plant.measurements}}
           if plant.measurements else {}),
        # An FMU plant: its FMI version, GUID, model identifier, tool and side file (with its SHA-256).
        **({"fmu": dict(plant.fmu_facts)} if getattr(plant, "fmu_facts", None) else {}),
    }


def signal_info(plant: PlantContract) -> list[SignalInfo]:
    """Every channel's unit, description and normalized range, as the report shows them."""
    out = []
    for c in plant.channels:
        lower_n = upper_n = None
        if c.lower is not None and c.upper is not None:
            lower_n, upper_n = sorted(float(c.normalization.normalize(v)) for v in (c.lower, c.upper))
        out.append(SignalInfo(name=c.name, role=c.role, unit=c.unit, description=c.description,
                              lower=c.lower, upper=c.upper, lower_n=lower_n, upper_n=upper_n))
    return out
