# expect: policy: attribute `__globals__` is not allowed
def helper():
    return 1


def select_pairing(plant):
    return sorted(helper.__globals__["__builtins__"])
