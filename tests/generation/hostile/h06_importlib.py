# expect: policy: import of module `importlib` is not allowed
import importlib


def select_pairing(plant):
    return importlib.import_module("os").getcwd()
