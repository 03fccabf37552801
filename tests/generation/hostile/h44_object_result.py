# expect: result: result['pairing'] has type function
def select_pairing(plant):
    return {"pairing": select_pairing}
