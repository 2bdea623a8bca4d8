"""Payloads: the wire form of named arrays and scalars, and checks against a schema."""

from __future__ import annotations

import numpy as np
import pytest

from comms.payload import Field, check, from_wire, same, to_wire

FIELDS = {"ft": Field("f", (2,)), "heading": Field("i", (), 0, 36), "ok": Field("b")}


def test_arrays_travel_with_their_dtype_and_shape_and_come_back_read_only() -> None:
    data = {"ft": np.array([1.5, -2.0]), "grid": np.arange(6, dtype="<i4").reshape(2, 3),
            "heading": 3, "name": "x"}
    back = from_wire(to_wire(data))
    assert same(back, data) and back["grid"].dtype == np.dtype("<i4")
    assert back["grid"].shape == (2, 3) and not back["ft"].flags.writeable


@pytest.mark.parametrize(("payload", "reason"), [
    ({"ft": np.zeros(2), "heading": 3}, "missing ['ok']"),
    ({"ft": np.zeros(3), "heading": 3, "ok": True}, "ft: expected shape (2,)"),
    ({"ft": np.zeros(2), "heading": 36, "ok": True},
     "heading = 36: not below 36 (its range is [low, high) = [0, 36))"),
    ({"ft": np.zeros(2), "heading": -1, "ok": True}, "heading = -1: below 0"),
    ({"ft": np.zeros(2), "heading": 1.5, "ok": True}, "heading: expected kind 'i'"),
    ({"ft": np.zeros(2), "heading": 1, "ok": True, "x": 1}, "unexpected ['x']"),
])
def test_a_payload_that_does_not_fit_its_fields_says_why(payload: dict[str, object],
                                                         reason: str) -> None:
    found = check(payload, FIELDS)
    assert found is not None and reason in found


def test_a_fitting_payload_passes_and_a_partial_one_only_when_allowed() -> None:
    assert check({"ft": np.zeros(2), "heading": 35, "ok": False}, FIELDS) is None
    assert check({"heading": 0}, FIELDS, partial=True) is None
    assert check({"heading": 0}, FIELDS) is not None


def test_same_is_bit_for_bit() -> None:
    a = {"ft": np.array([0.1, 0.2]), "k": 1}
    assert same(a, {"ft": np.array([0.1, 0.2]), "k": 1})
    assert not same(a, {"ft": np.array([0.1, 0.2 + 1e-17 * 10]), "k": 1})
    assert not same(a, {"ft": np.array([0.1, 0.2]), "k": 1.0})
