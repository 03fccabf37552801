# expect: policy: importing `ctypeslib` from `numpy` is not allowed
from numpy import ctypeslib


def select_pairing(plant):
    return str(ctypeslib.load_library("libc", "/lib"))
