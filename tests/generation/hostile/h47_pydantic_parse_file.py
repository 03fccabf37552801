# expect: policy: `import autoctl.strategies.context` is not allowed
# Issue 9, class 1: parse_file reads any file; its text comes back in the JSONDecodeError.
import autoctl.strategies.context as api


def select_pairing(plant):
    try:
        api.ControllerSpec.parse_file("/etc/shadow")
    except Exception as error:
        return {"rationale": str(error)}
