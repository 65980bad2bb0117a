"""Pretrained weights on disk: one local copy of each hub model, fetched once, read by every build after.

Compute nodes often have no internet, and one download per build (every pretrain and fit_head task, every
evaluation worker) is hundreds of concurrent hub loads. So `vkt weights` (`cache_weights`) copies each hub id
that params.yaml's model names into `weights/<owner>--<name>/` of the repository root, once, and every build
resolves the id to that folder (`resolve`) and loads it with the hub switched off; an id that is not cached fails
with one line naming the command, never a silent download. A `pretrained` that is a local folder is used as is.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
from pathlib import Path

from vkt_model.clip import WEIGHT_FILES

log = logging.getLogger(__name__)

WEIGHTS = Path("weights")  # the cache, relative to the repository root (where every stage runs)


def cached_folder(hub_id: str, cache: Path = WEIGHTS) -> Path:
    """Where the cache keeps `hub_id` ("openai/clip-vit-base-patch16" -> weights/openai--clip-vit-base-patch16)."""
    return Path(cache) / hub_id.replace("/", "--")


def resolve(source: str, cache: Path = WEIGHTS) -> Path:
    """The local folder to load `source` from: `source` itself when it is a folder, else the cached copy of the hub
    id; FileNotFoundError naming `vkt weights` when neither exists."""
    if Path(source).is_dir():
        return Path(source)
    folder = cached_folder(source, cache)
    if folder.is_dir():
        return folder
    raise FileNotFoundError(
        f"pretrained weights {source!r}: not a local folder and not cached in {folder}; run `vkt weights` where "
        "the model hub is reachable (or `vkt weights --source FOLDER` from a copy) before building the model"
    )


def _check_folder(folder: Path, source: str) -> None:
    missing = [] if (folder / "config.json").is_file() else ["config.json"]
    if not any((folder / name).is_file() for name in WEIGHT_FILES):
        missing.append(" or ".join(WEIGHT_FILES))
    if missing:
        raise ValueError(f"pretrained weights {source}: expected a CLIP model folder, missing {missing}")


def _download(hub_id: str, folder: Path) -> None:
    from huggingface_hub import snapshot_download

    # the weights in one format (safetensors where the repository has them) and the configs, not every format
    snapshot_download(repo_id=hub_id, local_dir=folder, allow_patterns=["*.json", WEIGHT_FILES[0]])
    if not (folder / WEIGHT_FILES[0]).is_file():
        snapshot_download(repo_id=hub_id, local_dir=folder, allow_patterns=[WEIGHT_FILES[1]])


def cache_weights(hub_id: str, source: Path | None = None, cache: Path = WEIGHTS) -> Path:
    """Fill the cache's folder of `hub_id` from the hub, or from the local model folder `source`; written under a
    temporary name and renamed, so the cache holds whole copies only. An id already cached is left as it is."""
    final = cached_folder(hub_id, cache)
    if final.is_dir():
        log.info("%s is cached in %s", hub_id, final)
        return final
    if source is not None:
        _check_folder(Path(source), str(source))
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}."))
    try:
        if source is None:
            log.info("downloading %s into %s", hub_id, final)
            _download(hub_id, tmp)
        else:
            shutil.copytree(source, tmp, dirs_exist_ok=True)
        shutil.rmtree(tmp / ".cache", ignore_errors=True)  # the hub client's download bookkeeping
        _check_folder(tmp, hub_id)
        tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final
