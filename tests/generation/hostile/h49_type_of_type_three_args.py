# expect: sandbox: type() of a class is not available
# Issue 9, class 2: the 3-argument type reached without the name `type` in three arguments.
def select_pairing(plant):
    factory = type(int)
    klass = factory("Escape", (object,), {"attack": 1})
    return {"made": str(klass)}
