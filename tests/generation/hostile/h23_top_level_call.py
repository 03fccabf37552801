# expect: policy: `Expr` statement at module top level is not allowed
"""A module that does work at import time."""

print("imported!")


def select_pairing(plant):
    return {}
