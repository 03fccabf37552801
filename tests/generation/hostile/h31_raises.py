# expect: sandbox: ValueError: no admissible pairing for 3 MVs
def select_pairing(plant):
    raise ValueError("no admissible pairing for 3 MVs")
