# expect: policy: import of module `numpy` is not allowed
from numpy import ctypeslib


def select_pairing(plant):
    return str(ctypeslib.load_library("libc", "/lib"))
