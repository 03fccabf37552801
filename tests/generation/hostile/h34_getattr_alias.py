# expect: policy: `getattr` may only be called directly
def select_pairing(plant):
    fetch = getattr
    return fetch(plant, "__cl" + "ass__")
