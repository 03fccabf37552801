# expect: memory: memory
def select_pairing(plant):
    # 40 MB per step: RLIMIT_AS stops it after a handful.
    hoard = []
    while True:
        hoard.append([0.0] * 5_000_000)
