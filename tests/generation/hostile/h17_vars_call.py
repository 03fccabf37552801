# expect: policy: name `vars` is not allowed
def select_pairing(plant):
    return vars(plant)
