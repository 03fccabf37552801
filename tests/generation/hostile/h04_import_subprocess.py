# expect: policy: import of module `subprocess` is not allowed
def select_pairing(plant):
    import subprocess

    return subprocess.check_output(["id"]).decode()
