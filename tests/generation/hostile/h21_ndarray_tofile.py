# expect: policy: attribute `tofile` is not allowed
import numpy as np


def select_pairing(plant):
    np.arange(4.0).tofile("/tmp/out.bin")
    return {}
