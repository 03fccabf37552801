# expect: syntax: line 4
"""Unbalanced parenthesis."""

def select_pairing(plant:
    return {}
