# expect: result: result['gains'][0] is +inf
def select_pairing(plant):
    return {"gains": [1e308 * 10, 1.0]}
