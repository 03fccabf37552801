# expect: exports: missing required top-level function(s): select_pairing
def choose_pairs(plant):
    return {}
