# expect: sandbox: module 'numpy.matrixlib' is not reachable from generated code
import numpy as np


def select_pairing(plant):
    return str(np.matrixlib)
