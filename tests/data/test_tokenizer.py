"""CLIP's BPE tokenizer offline, with the ids the pretrained text encoder expects."""

from __future__ import annotations

import pytest

from vkt_data.tokenizer import InstructionTokens, clip_vocabulary, find_bpe_file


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


def test_the_ids_are_transformers_clip_tokenizers_on_the_same_vocabulary():
    """transformers' CLIPTokenizer, built over the same vocabulary, on instructions of every kind the environments
    phrase and on what a user may type (capitals, digits, contractions, punctuation, accents, runs of spaces)."""
    from transformers import CLIPTokenizer

    ours = InstructionTokens()
    vocabulary, merges = clip_vocabulary()
    reference = CLIPTokenizer(vocab=vocabulary, merges=merges)
    corpus = [
        "push the button",
        "Open the drawer, then close it again.",
        "pick up the red block and put it in the drawer",
        "Stack the blue block on top of the pink one!!",
        "turn on the LED   and   the light-bulb",
        "don't move the slider; it's 2 cm too far (20mm)",
        "place the cup into the blue box #3 @ 45°",
        "déplace le cube à gauche",
        "transfer the cube from the left arm to the right",
        "rotate_pink_block_left",
    ]
    for text in corpus:
        expected = reference(text, truncation=True, max_length=77)["input_ids"]
        assert ours(text).tolist() == expected, text
    short = InstructionTokens(max_length=6)
    assert short(corpus[2]).tolist() == reference(corpus[2], truncation=True, max_length=6)["input_ids"]
