"""Plant layer: the contract, the source-model adapter and the normalized wrapper."""

from .adapter import load_plant
from .channels import Channel, NormalizationMap, SourceMap, StateInfo
from .contract import PlantContract

__all__ = ["Channel", "NormalizationMap", "PlantContract", "SourceMap", "StateInfo", "load_plant"]
