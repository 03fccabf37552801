# expect: policy: name `compile` is not allowed
def select_pairing(plant):
    code = compile("1 + 1", "x", "eval")
    return {"code": str(code)}
