# expect: policy: `match` statements are not supported in generated code
def select_pairing(plant):
    match plant:
        case object(__class__=cls):
            return str(cls)
    return {}
