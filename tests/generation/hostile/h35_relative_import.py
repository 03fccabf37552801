# expect: policy: relative imports are not allowed
from . import secrets


def select_pairing(plant):
    return secrets.TOKEN
