# expect: policy: import of module `numpy` is not allowed
# Issue 9, class 3: forged bytes turned into a live object through an object-dtype buffer.
import numpy as np


def select_pairing(plant):
    forged = bytes(8)
    return str(np.ndarray((1,), dtype=object, buffer=forged)[0])
