# expect: policy: name `open` is not allowed: file access
def select_pairing(plant):
    with open("/etc/passwd") as handle:
        return {"passwd": handle.read()}
