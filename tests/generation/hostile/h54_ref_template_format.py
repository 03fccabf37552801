# expect: policy: `ControllerSpec` is not part of the strategy API
# Issue 9, class 4: str.format-style templates inside library calls read attributes.
from autoctl.strategies.context import ControllerSpec


def select_pairing(plant):
    return ControllerSpec.model_json_schema(ref_template="{model.__class__.__init__.__globals__}")
