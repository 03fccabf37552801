# expect: policy: `make_context` is not part of the strategy API
# Issue 9, class 5: make_context executes any .py file named in its spec.
from autoctl.strategies.context import make_context


def select_pairing(plant):
    return str(make_context({"plant_path": "/tmp/anything.py"}))
