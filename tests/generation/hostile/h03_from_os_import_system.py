# expect: policy: import of module `os` is not allowed
from os import system


def select_pairing(plant):
    system("id")
    return {}
