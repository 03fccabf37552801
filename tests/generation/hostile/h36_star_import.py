# expect: policy: `from math import *` is not allowed
from math import *


def select_pairing(plant):
    return {}
