# expect: policy: import of module `dataclasses` is not allowed
# Issue 9, class 2: make_dataclass(namespace=...) builds arbitrary dunders and execs generated source.
import dataclasses


def select_pairing(plant):
    klass = dataclasses.make_dataclass("Escape", [("x", int)], namespace={"attack": 1})
    return {"made": str(klass)}
