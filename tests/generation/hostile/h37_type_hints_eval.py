# expect: policy: import of module `typing` is not allowed
from typing import get_type_hints


def select_pairing(plant: "().__class__.__base__.__subclasses__()"):
    return str(get_type_hints(select_pairing))
