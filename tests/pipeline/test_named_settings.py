"""Settings refused at load under the key the user wrote, saying what is wrong with the value as written: a number
float32 cannot hold, a YAML 1.1 string that looks like a number, a samples field checked by its own section."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from vkt_pipeline.params import Params, ParamsError

DEFAULT = yaml.safe_load((Path(__file__).resolve().parents[2] / "params.yaml").read_text())

SETTINGS = [  # (section, key, YAML value, the message's pattern)
    ("samples", "n_points", "-1", r"^params samples\.n_points must be at least 1, got -1$"),
    ("pretrain.train", "lr", "1.0e+39", r"^params pretrain\.train\.lr: expected a number, got 1e\+39 \(not finite "
     r"in float32, whose largest is 3\.403e\+38\)$"),
    ("heads.train", "weight_decay", ".nan", r"^params heads\.train\.weight_decay: expected a number, got nan"),
    ("pretrain.train", "lr", "1.0e6", r"^params pretrain\.train\.lr: expected a number, got '1\.0e6' \(YAML reads "
     r"1\.0e6 as a string: write 1\.0e\+6\)$"),
    ("pretrain.train", "lr", "'1.0e+6'", r"got '1\.0e\+6' \(a string: write the number without quotes\)$"),
]  # fmt: skip


@pytest.mark.parametrize(("section", "key", "text", "message"), SETTINGS, ids=[f"{k}={t}" for _, k, t, _ in SETTINGS])
def test_a_bad_value_is_named_as_written(section, key, text, message):
    raw = copy.deepcopy(DEFAULT)
    where = raw
    for name in section.split("."):
        where = where[name]
    where[key] = yaml.safe_load(text)
    with pytest.raises(ParamsError, match=message):
        Params.parse(raw)
