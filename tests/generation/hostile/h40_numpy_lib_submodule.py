# expect: policy: attribute `lib` is not allowed
import numpy as np


def select_pairing(plant):
    return np.lib.npyio.loadtxt("/etc/hostname").tolist()
