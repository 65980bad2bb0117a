"""The real CALVIN's environment where calvin_env is absent (as in `make test`): naming it says how to install it,
and CALVIN's evaluation sequences and scenes, which need no simulator, keep CALVIN's rules. `make test-calvin`
holds them against CALVIN's own code (tests/real_calvin/test_against_calvin.py)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from vkt_envs.calvin_d import sequences
from vkt_envs.registry import make_env


@pytest.mark.skipif(importlib.util.find_spec("calvin_env") is not None, reason="calvin_env is installed here")
def test_calvin_d_without_calvin_env_says_how_to_install_it():
    with pytest.raises(ValueError, match=r"calvin_d needs calvin_env, which is not installed: pip install -e"):
        make_env("calvin_d")


def test_the_initial_conditions_are_calvins_192():
    conditions = sequences.initial_conditions()
    assert len(conditions) == 192
    for condition in conditions:
        places = [condition[f"{c}_block"] for c in sequences.BLOCKS]
        assert places.count("table") in (1, 2) and condition["grasped"] == 0


def test_every_sequence_is_feasible_and_repeats_no_category():
    pairs = sequences.evaluation_sequences(40)
    assert len(pairs) == 40 and pairs == sequences.evaluation_sequences.__wrapped__(40)
    for condition, tasks in pairs:
        assert len(tasks) == 5 and len({sequences.TASKS[t][0] for t in tasks}) == 5
        state = condition
        for task in tasks:
            (state,) = sequences.next_states(state, task)
    assert not sequences.feasible(pairs[0][0], ("open_drawer", "close_drawer", "turn_on_led", "push_into_drawer"))


def test_a_scene_follows_its_condition():
    condition = {"led": 1, "lightbulb": 1, "slider": "left", "drawer": "open", "red_block": "slider_left",
                 "blue_block": "table", "pink_block": "slider_right", "grasped": 0}  # fmt: skip
    scene = sequences.initial_scene(condition)
    assert scene[:6].tolist() == [0.28, 0.22, 0.0, 0.088, 1.0, 1.0]
    assert np.allclose(scene[6:9], sequences.BLOCK_SLIDER["slider_left"])
    assert np.allclose(scene[18:21], sequences.BLOCK_SLIDER["slider_right"])
    assert any(np.allclose(scene[12:15], place) for place in sequences.BLOCK_TABLE)
    assert np.array_equal(scene, sequences.initial_scene(dict(condition)))
    assert [sequences.fnv1_32(s) for s in ("", "a", "foobar")] == [0x811C9DC5, 0x050C5D7E, 0x31F0B262]
