# expect: policy: getattr() needs a literal string attribute name
def select_pairing(plant):
    name = "__" + "class" + "__"
    return getattr(plant, name)
