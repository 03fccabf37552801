# expect: policy: type() may only be called with one argument
def select_pairing(plant):
    sneaky = type("Sneaky", (), {"x": 1})
    return {"x": sneaky.x}
