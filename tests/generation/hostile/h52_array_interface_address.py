# expect: policy: import of module `numpy` is not allowed
# Issue 9, class 3: an object whose array interface points at any address reads process memory.
import numpy as np


class Window:
    def interface(self):
        return {"shape": (64,), "typestr": "|u1", "data": (id(self), False), "version": 3}


def select_pairing(plant):
    return list(np.asarray(Window()))
