"""A plant as plain data: the contract's numbers and its CasADi functions, serialized.

The sandbox must not execute the user's model file again (it may have side effects at import, and
it is not the sandbox's business). For a traceable plant the parent sends
:func:`describe_plant`'s dict instead, and the child rebuilds an equivalent contract with
:func:`plant_from_description`: channels, states, constants and tolerances as numbers, ``rhs`` and
``outputs`` (and the secondary measurements' function, where the plant has them) as
``casadi.Function.serialize`` text (an FMU plant: its binding to the unzipped FMU,
which the child loads from a read-only folder). A NumPy-only model (``symbolic="callback"``) has
no serializable form; :func:`describe_plant` returns ``None`` and the model text is used instead.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import casadi as ca

from .channels import Channel, NormalizationMap, SourceMap, StateInfo
from .contract import PlantContract

__all__ = ["describe_plant", "plant_from_description"]

_VERSION = 1


def describe_plant(plant: PlantContract) -> dict[str, Any] | None:
    """The contract as JSON data, or ``None`` for a callback (NumPy-only) plant.

    An FMU plant (:class:`~autoctl.plant.fmu.FmuPlantContract`) is described by its binding to the
    unzipped FMU instead of serialized functions, with ``"folders"``: what the sandbox child must see
    read-only to load the FMU itself (:func:`autoctl.plant.fmu.fmu_description`).
    """
    from .fmu import FmuPlantContract, fmu_description

    is_fmu = isinstance(plant, FmuPlantContract)
    if plant.symbolic != "auto" and not is_fmu:
        return None
    data = {
        "version": _VERSION,
        "name": plant.name,
        "description": plant.description,
        "states": [asdict(state) for state in plant.states],
        "channels": {group: [_channel(c) for c in getattr(plant, group)] for group in ("mvs", "cvs", "disturbances")},
        "constants": dict(plant.constants),
        "time_unit": plant.time_unit,
        "steady_state_tolerance": plant.steady_state_tolerance,
        "source_sha256": plant.source_sha256,
        "rhs_name": plant.rhs_name,
        "outputs_name": plant.outputs_name,
        # The design overrides a strategy may read (a pinned pairing, monitored CVs, set-point steps).
        "control": dict(plant.control),
    }
    if is_fmu:
        return data | fmu_description(plant)
    data |= {"rhs": plant.rhs_function.serialize(), "outputs": plant.output_function.serialize()}
    if plant.measurements:  # (a plant without them is described as before they existed)
        data |= {"measurements": [_channel(c) for c in plant.measurements],
                 "measurement_outputs": plant.measurement_function.serialize()}
    return data


def plant_from_description(data: dict[str, Any]) -> PlantContract:
    """Rebuild the contract :func:`describe_plant` described (checked again at construction)."""
    if data.get("version") != _VERSION:
        raise ValueError(f"unsupported plant description version {data.get('version')!r}")
    channels = {group: tuple(_from_channel(c) for c in data["channels"][group]) for group in ("mvs", "cvs", "disturbances")}
    fields = dict(
        name=data["name"], description=data["description"],
        states=tuple(StateInfo(**state) for state in data["states"]),
        constants=data["constants"], time_unit=data["time_unit"],
        steady_state_tolerance=data["steady_state_tolerance"], source_path=None,
        source_sha256=data["source_sha256"], rhs_name=data["rhs_name"], outputs_name=data["outputs_name"],
        control=dict(data.get("control") or {}), **channels,
    )
    if "fmu" in data:
        from .fmu import fmu_plant_from_description

        return fmu_plant_from_description(data["fmu"], fields)
    rhs = _callable(ca.Function.deserialize(data["rhs"]), data["rhs_name"])
    outputs = _callable(ca.Function.deserialize(data["outputs"]), data["outputs_name"])
    if data.get("measurements"):
        fields |= {"measurements": tuple(_from_channel(c) for c in data["measurements"]),
                   "measurement_outputs": _callable(ca.Function.deserialize(data["measurement_outputs"]),
                                                    "measurement_outputs")}
    return PlantContract(rhs=rhs, outputs=outputs, symbolic="auto", **fields)


def _channel(channel: Channel) -> dict[str, Any]:
    return {
        "name": channel.name, "role": channel.role, "unit": channel.unit, "nominal": channel.nominal,
        "normalization": channel.normalization.to_dict(), "lower": channel.lower, "upper": channel.upper,
        "source_map": [channel.source_map.offset, channel.source_map.scale], "description": channel.description,
    } | ({} if channel.measured else {"measured": False})


def _from_channel(data: dict[str, Any]) -> Channel:
    offset, scale = data["source_map"]
    return Channel(
        name=data["name"], role=data["role"], unit=data["unit"], nominal=data["nominal"],
        normalization=NormalizationMap.from_dict(data["normalization"]), lower=data["lower"], upper=data["upper"],
        source_map=SourceMap(offset, scale), description=data["description"], measured=bool(data.get("measured", True)),
    )


def _callable(function: ca.Function, name: str):
    """``f(t, x, u, d)`` over a deserialized Function: traces with symbols, evaluates with numbers."""

    def call(t, x, u, d):
        return function(t, x, u, d)

    call.__name__ = name
    return call
