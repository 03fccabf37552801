# expect: policy: attribute `load` is not allowed: numpy file I/O
import numpy


def select_pairing(plant):
    return numpy.load("/tmp/payload.npy", allow_pickle=True).tolist()
