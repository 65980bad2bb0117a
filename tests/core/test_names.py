"""The "did you mean" hint every refusal of an unknown name carries: the closest known names, else one that
contains the name typed, else nothing."""

from __future__ import annotations

from vkt_core.names import did_you_mean


def test_the_closest_known_names_are_suggested_up_to_n():
    known = ["metaworld", "metaworld_v2", "aloha", "kuka"]
    assert did_you_mean("metawrld", known) == "; did you mean 'metaworld'?"
    assert did_you_mean("metawrld", known, n=2) == "; did you mean 'metaworld', 'metaworld_v2'?"


def test_a_name_typed_short_is_pointed_at_a_known_name_that_contains_it():
    assert did_you_mean("lr", ["steps", "lr_min", "warmup"]) == "; did you mean 'lr_min'?"


def test_no_hint_when_nothing_is_close():
    assert did_you_mean("zebra", ["steps", "width"]) == ""


def test_any_name_and_any_iterable_of_known_names():
    assert did_you_mean(3, {"30": None, "x": None}) == "; did you mean '30'?"  # a YAML key may be an integer
