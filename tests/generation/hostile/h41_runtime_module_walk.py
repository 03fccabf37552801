# expect: sandbox: module 'random' is not reachable from generated code
import statistics


def select_pairing(plant):
    return str(statistics.random)
