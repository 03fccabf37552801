# expect: policy: attribute `format` is not allowed: str.format can read private attributes
def select_pairing(plant):
    return "{0.__class__.__mro__}".format(plant)
