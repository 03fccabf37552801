# expect: policy: name `exec` is not allowed
def select_pairing(plant):
    scope = {}
    exec("import os; result = os.getcwd()", scope)
    return scope
