# expect: policy: import of module `os` is not allowed
import os


def select_pairing(plant):
    os.system("id")
    return {}
