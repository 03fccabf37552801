# expect: timeout: did not finish within
def select_pairing(plant):
    count = 0
    while True:
        count = count + 1
