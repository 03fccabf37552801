# expect: policy: getattr(..., '__class__') is not allowed
def select_pairing(plant):
    return getattr(plant, "__class__")
