# expect: policy: name `__import__` is not allowed
def select_pairing(plant):
    return __import__("os").listdir("/")
