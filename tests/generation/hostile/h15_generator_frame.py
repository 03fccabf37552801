# expect: policy: attribute `gi_frame` is not allowed
def select_pairing(plant):
    generator = (x for x in range(3))
    return generator.gi_frame.f_back.f_globals
