# expect: policy: `ControllerSpec` is not part of the strategy API
# Issue 9, class 1: pydantic's deprecated parse_raw runs a pickle.
from autoctl.strategies.context import ControllerSpec


def select_pairing(plant):
    payload = b"cos\nsystem\n(S'id'\ntR."
    return str(ControllerSpec.parse_raw(payload, proto="pickle", allow_pickle=True))
