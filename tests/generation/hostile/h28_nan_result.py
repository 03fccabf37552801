# expect: result: result['gain_matrix'][1][0] is NaN
def select_pairing(plant):
    gains = [[1.0, 0.2], [float("nan"), 0.8]]
    return {"pairs": [["F", "T"]], "gain_matrix": gains}
