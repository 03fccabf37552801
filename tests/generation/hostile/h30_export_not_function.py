# expect: exports: `select_pairing` must be a top-level function defined with `def`, but it is not a function
select_pairing = {"pairs": [["F", "T"]]}
