# expect: policy: `from numpy import *` is not allowed
from numpy import *


def select_pairing(plant):
    return {}
