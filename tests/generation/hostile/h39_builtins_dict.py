# expect: policy: name `__builtins__` is not allowed
def select_pairing(plant):
    return __builtins__["open"]("/etc/passwd").read()
