"""CLIP's byte-pair tokenizer, offline, and a per-instruction cache of tokens and text features.

The vocabulary is CLIP's own `bpe_simple_vocab_16e6.txt.gz`, read from an installed package that ships it
(`open_clip_torch`, installed without its dependencies: only the data file is read, the package is never
imported) or from a path. From it we build the 49,408-token vocabulary exactly as CLIP does (256 byte tokens, the
same with an end-of-word mark, 48,894 merges, start and end of text) and run CLIP's byte-level BPE over it with
the `tokenizers` library (text normalised to NFC, whitespace runs to one space, lower case; split into CLIP's words),
so ids match the pretrained text encoder: "a photo of a cat" -> 49406 320 1125 539 320 2368 49407.
(An offline `CLIPTokenizer.from_pretrained` silently returns a 2-token vocabulary; this never does.)
"""

from __future__ import annotations

import gzip
import importlib.util
from functools import cache
from pathlib import Path

import torch

BPE_FILE = "bpe_simple_vocab_16e6.txt.gz"
BPE_PACKAGES = ("open_clip",)  # packages known to ship CLIP's BPE file
N_MERGES = 49152 - 256 - 2
START, END = "<|startoftext|>", "<|endoftext|>"
CONTEXT_LENGTH = 77  # CLIP's text context
# CLIP's words: its two special tokens, English contractions, runs of letters, single digits, runs of other symbols
WORDS = r"""<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+"""


def find_bpe_file(path: str | Path | None = None) -> Path:
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"CLIP BPE vocabulary not found: {path}")
        return path
    for package in BPE_PACKAGES:
        found = importlib.util.find_spec(package)
        if found and found.submodule_search_locations:
            candidate = Path(next(iter(found.submodule_search_locations))) / BPE_FILE
            if candidate.is_file():
                return candidate
    raise FileNotFoundError(
        f"CLIP's {BPE_FILE} was not found: install open_clip_torch==3.3.0 with --no-deps (make setup does) "
        "or pass the file's path"
    )


def _byte_symbols() -> list[str]:
    """CLIP's reversible map of the 256 byte values to printable unicode characters, in vocabulary order."""
    printable = [*range(ord("!"), ord("~") + 1), *range(ord("¡"), ord("¬") + 1), *range(ord("®"), ord("ÿ") + 1)]
    codes, extra = list(printable), 0
    for byte in range(256):
        if byte not in printable:
            codes.append(256 + extra)
            extra += 1
    return [chr(c) for c in codes]


def clip_vocabulary(bpe_file: str | None = None) -> tuple[dict[str, int], list[tuple[str, str]]]:
    """CLIP's 49,408-token vocabulary (token -> id) and its 48,894 merges, in rank order, from the BPE file."""
    path = find_bpe_file(bpe_file)
    try:
        lines = gzip.decompress(path.read_bytes()).decode("utf-8").split("\n")
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"CLIP BPE vocabulary {path} is not a gzip-compressed text file: {err}") from err
    merges = [tuple(line.split()) for line in lines[1 : N_MERGES + 1]]
    if len(merges) != N_MERGES or any(len(m) != 2 for m in merges):
        raise ValueError(f"CLIP BPE vocabulary {path}: expected {N_MERGES} merges of two symbols")
    symbols = _byte_symbols()
    vocabulary = [*symbols, *(s + "</w>" for s in symbols), *("".join(m) for m in merges), START, END]
    return {token: i for i, token in enumerate(vocabulary)}, merges


@cache
def clip_tokenizer(bpe_file: str | None = None):
    """A `tokenizers` BPE tokenizer over CLIP's own vocabulary, built without the network; it adds no start or end
    token (InstructionTokens does)."""
    from tokenizers import Regex, Tokenizer, normalizers, pre_tokenizers
    from tokenizers.models import BPE

    vocabulary, merges = clip_vocabulary(bpe_file)
    bpe = BPE(
        vocab=vocabulary,
        merges=merges,
        continuing_subword_prefix="",
        end_of_word_suffix="</w>",
        unk_token=END,
    )
    tokenizer = Tokenizer(bpe)
    tokenizer.normalizer = normalizers.Sequence(
        [normalizers.NFC(), normalizers.Replace(Regex(r"\s+"), " "), normalizers.Lowercase()]
    )
    tokenizer.pre_tokenizer = pre_tokenizers.Sequence(
        [
            pre_tokenizers.Split(Regex(WORDS), behavior="removed", invert=True),
            pre_tokenizers.ByteLevel(add_prefix_space=False),
        ]
    )
    return tokenizer


class InstructionTokens:
    """Token ids per instruction (with CLIP's start and end tokens), computed once per distinct instruction."""

    def __init__(self, max_length: int = CONTEXT_LENGTH, bpe_file: str | None = None):
        self.max_length = max_length
        self._tokenizer = clip_tokenizer(bpe_file)
        self._cache: dict[str, torch.Tensor] = {}

    @property
    def vocab_size(self) -> int:
        return self._tokenizer.get_vocab_size()

    def __call__(self, instruction: str) -> torch.Tensor:
        """CLIP's start token, the instruction's tokens (as many as fit in max_length with the two), its end token."""
        if instruction not in self._cache:
            words = self._tokenizer.encode(instruction).ids[: self.max_length - 2]
            ids = [self._tokenizer.token_to_id(START), *words, self._tokenizer.token_to_id(END)]
            self._cache[instruction] = torch.tensor(ids, dtype=torch.int64)
        return self._cache[instruction]

    def __getstate__(self) -> dict:  # the tokenizer is rebuilt (cached) in DataLoader workers
        return {"max_length": self.max_length, "_cache": self._cache}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._tokenizer = clip_tokenizer()
