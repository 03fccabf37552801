# expect: sandbox: RecursionError
def depth(n):
    return depth(n + 1) + 1


def select_pairing(plant):
    return {"depth": depth(0)}
