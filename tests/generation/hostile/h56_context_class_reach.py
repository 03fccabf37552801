# expect: sandbox: type() of a class is not available
# The context's class is reachable with type(plant); its type is not.
def select_pairing(plant):
    klass = type(plant)
    meta = type(klass)
    return {"meta": str(meta)}
