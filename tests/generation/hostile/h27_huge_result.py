# expect: result: exceeds the result limit of 100000 bytes
def select_pairing(plant):
    return {"noise": [0.5] * 1_000_000}
