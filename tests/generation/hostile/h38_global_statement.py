# expect: policy: `global` statements are not allowed
CALLS = 0


def select_pairing(plant):
    global CALLS
    CALLS = CALLS + 1
    return {"calls": CALLS}
