# expect: sandbox: name 'hash' is not defined
# Issue 9, class 3: hash()/repr() address leaks locate func_globals; hash is gone.
def select_pairing(plant):
    return {"address": hash(select_pairing)}
