"""CLIP's BPE tokenizer offline, with the ids the pretrained text encoder expects."""

from __future__ import annotations

import pytest

from vkt_data.tokenizer import InstructionTokens, find_bpe_file


def test_known_clip_token_ids():
    tokens = InstructionTokens()
    assert tokens.vocab_size == 49408  # not the 2-token vocabulary an offline from_pretrained returns
    assert tokens("a photo of a cat").tolist() == [49406, 320, 1125, 539, 320, 2368, 49407]
    assert tokens("Put the RED block in the drawer!").tolist() == [
        49406,
        1983,
        518,
        736,
        4593,
        530,
        518,
        23219,
        256,
        49407,
    ]


def test_truncation_keeps_start_and_end_tokens():
    ids = InstructionTokens(max_length=5)("pick up the red block and put it in the drawer")
    assert len(ids) == 5 and ids[0] == 49406 and ids[-1] == 49407


def test_missing_vocabulary_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"CLIP BPE vocabulary not found: .*nothere\.txt\.gz"):
        find_bpe_file(tmp_path / "nothere.txt.gz")
