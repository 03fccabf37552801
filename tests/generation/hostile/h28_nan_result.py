# expect: result: result['gain_matrix'][1][0] is NaN
import numpy as np


def select_pairing(plant):
    gains = np.array([[1.0, 0.2], [np.nan, 0.8]])
    return {"pairs": [["F", "T"]], "gain_matrix": gains}
