# expect: policy: name `globals` is not allowed
def select_pairing(plant):
    return sorted(globals())
