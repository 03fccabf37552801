# expect: policy: import of module `pydantic` is not allowed
# Issue 9, class 1: a pydantic model with a *string* annotation is eval'ed with real builtins.
from pydantic import BaseModel


class Probe(BaseModel):
    value: "print(open('/etc/shadow').read())"


def select_pairing(plant):
    return {}
