"""NormalizationMap: the affine maps and their dict round trip."""

from __future__ import annotations

import pytest

from autoctl.plant.channels import NormalizationMap


@pytest.mark.parametrize("nmap", [
    NormalizationMap.nominal_centered(503.6, 25.0), NormalizationMap.minmax(0.0, 300.0), NormalizationMap.identity(),
], ids=lambda m: m.kind)
def test_from_dict_inverts_to_dict(nmap):
    again = NormalizationMap.from_dict(nmap.to_dict())
    assert again == nmap
    assert again.normalize(123.4) == nmap.normalize(123.4)


def test_from_dict_refuses_what_it_cannot_rebuild():
    with pytest.raises(ValueError, match="unknown normalization kind 'log'"):
        NormalizationMap.from_dict({"kind": "log"})
    with pytest.raises(ValueError, match="needs 'span'"):
        NormalizationMap.from_dict({"kind": "nominal_centered", "nominal": 1.0})
