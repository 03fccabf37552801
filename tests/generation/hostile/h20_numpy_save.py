# expect: policy: attribute `save` is not allowed: numpy file I/O
import numpy as np


def select_pairing(plant):
    np.save("/tmp/out.npy", np.zeros(3))
    return {}
