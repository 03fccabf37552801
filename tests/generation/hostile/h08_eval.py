# expect: policy: name `eval` is not allowed: dynamic code execution
def select_pairing(plant):
    return eval("1 + 1")
