# expect: sandbox: may not modify attributes or items of a module object
import math


def select_pairing(plant):
    math.pi = 3.0
    return {}
