# expect: memory: memory
import numpy as np


def select_pairing(plant):
    # 40 MB of address space per step: RLIMIT_AS stops it after a handful, without the time it
    # would take to touch every page (see test_sandbox for a bomb that does touch its pages).
    hoard = []
    while True:
        hoard.append(np.empty(5_000_000))
