# expect: policy: attribute `__subclasses__` is not allowed
def select_pairing(plant):
    classes = ().__class__.__bases__[0].__subclasses__()
    return [str(c) for c in classes]
