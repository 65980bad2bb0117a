"""Profiles: experiments/NAME.yaml resolved into complete parameters, and params.yaml installed from one.

One home per value: experiments/NAME.yaml holds each profile. experiments/default.yaml is complete;
another profile starts with `overrides: default` (or another profile's name) and holds only what differs from it,
deep-merged onto it (`merge_profile`): a mapping merges key by key, null deletes the key (a run, a policy, a field
whose default then applies), any other value (a list too) replaces. So a run or policy of every profile is added
once, in experiments/default.yaml, and a profile's changes read as what it changes. `load_params(path)` and
`read_profile(path)` resolve a profile.

DVC reads params.yaml as it is, so params.yaml is always complete: `vkt profile NAME` (`install_profile`) writes
the resolved profile there, under a header naming its source, with every field of every section spelt out
(`vkt_pipeline.resolved`: where a profile sets none, the value of its dataclass default or model preset,
which stays that value's one home). So params.yaml shows DVC and its reader every number that changes a result,
and a default changed in code changes no installed params.yaml's results until it is installed again. The
profiles' comments are in experiments/. The committed params.yaml is the installed default: `dvc repro` on a fresh
clone runs it, `vkt profile default` (or `git checkout params.yaml`) restores it after another install, and
tests/pipeline/test_profiles.py checks that it is exactly what `vkt profile default` writes. Edit the default in
experiments/default.yaml, then run `vkt profile default`; an edit of params.yaml itself (as `dvc exp run
--set-param` makes) lasts until the next install.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from vkt_core.atomic_files import atomic_write
from vkt_pipeline.params import OVERRIDES, Params, ParamsError
from vkt_pipeline.resolved import resolved

INSTALLED = "params.yaml"  # what DVC reads, always complete: `install_profile` writes it


def _read_yaml(path: Path) -> Any:
    if not path.is_file():
        raise FileNotFoundError(f"parameter file not found: {path}")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ParamsError(f"{path}: not valid YAML: {err}") from err


def merge_profile(base: Any, changes: Any, path: str = "") -> Any:
    """`changes` deep-merged onto `base` (neither is modified): a mapping merges key by key, null deletes the key,
    any other value (a list too) replaces. Deleting a key `base` does not have is an error (a misspelt run or
    policy would otherwise be kept silently); a mapping that replaces another value merges onto an empty one."""
    if not isinstance(changes, dict):
        return copy.deepcopy(changes)
    merged = copy.deepcopy(base) if isinstance(base, dict) else {}
    for key, value in changes.items():
        where = f"{path}.{key}" if path else str(key)
        if value is None:
            if key not in merged:
                raise ParamsError(f"params {where}: null deletes a key, but the profile overridden has none here")
            del merged[key]
        else:
            merged[key] = merge_profile(merged.get(key), value, where)
    return merged


def _sources(path: Path) -> list[tuple[Path, Any]]:
    """The chain of files a parameter file resolves from, the file itself first: (path, raw) each."""
    chain = [(path, _read_yaml(path))]
    while isinstance(chain[-1][1], dict) and OVERRIDES in chain[-1][1]:
        file, raw = chain[-1]
        name = raw[OVERRIDES]
        where = f"{file} {OVERRIDES}"
        if not isinstance(name, str) or name in ("", ".", "..") or Path(name).name != name:
            raise ParamsError(
                f"params {where}: expected the name of a profile beside it in {file.parent}/, got {name!r}"
            )
        if file.name == INSTALLED:
            raise ParamsError(
                f"{file}: DVC reads params.yaml as it is, so it cannot override a profile ({OVERRIDES}: {name}): "
                f"`vkt profile NAME` installs a profile there complete"
            )
        if raw.get("profile") != file.stem:
            raise ParamsError(
                f"params {file} profile: expected the profile's own name {file.stem!r} (its results are labelled "
                f"with it), got {raw.get('profile')!r}"
            )
        base = file.parent / f"{name}.yaml"
        if not base.is_file():
            known = sorted(p.stem for p in file.parent.glob("*.yaml"))
            raise FileNotFoundError(f"{file}: {OVERRIDES} {name!r}, but there is no {base} (profiles: {known})")
        if any(base.resolve() == seen.resolve() for seen, _ in chain):
            cycle = " -> ".join(str(p) for p, _ in chain)
            raise ParamsError(f"{file}: {OVERRIDES} {name!r} makes a cycle ({cycle} -> {base})")
        chain.append((base, _read_yaml(base)))
    return chain


def _resolve(chain: list[tuple[Path, Any]]) -> Any:
    (_, raw), *bases = chain
    if not bases:
        return raw
    changes = {k: v for k, v in raw.items() if k != OVERRIDES}
    if not isinstance(bases[0][1], dict):
        raise ParamsError(f"params {bases[0][0]}: expected a mapping, got {type(bases[0][1]).__name__!r}")
    try:
        return merge_profile(_resolve(bases), changes)
    except ParamsError as err:
        raise ParamsError(f"{chain[0][0]}: {err}") from err


def read_profile(path: str | Path) -> Any:
    """The complete raw parameters of a parameter file: params.yaml or a complete profile as written; a profile
    with `overrides: NAME`, its changes merged onto experiments/NAME.yaml (itself resolved the same way)."""
    return _resolve(_sources(Path(path)))


def load_params(path: str | Path = INSTALLED) -> Params:
    """params.yaml, or a profile of experiments/ (resolved), validated."""
    return Params.parse(read_profile(path), str(path))


PER_ENVIRONMENT = (("pretrain", "augment"), ("pretrain", "mix_weights"), ("samples", "targets"))


def narrowed(params: Params, env: str, changes: dict, source: str) -> Params:
    """`params` narrowed to environment `env` (every per-environment entry to its own, no pretraining run, no
    policy, no Open-X), then `changes` merged onto it as a profile's are (`merge_profile`): what a positive control
    and a benchmark on one environment start from. `source` names the result in errors."""
    if env not in params.environments:
        raise ValueError(f"unknown environment {env!r}; params.yaml has {sorted(params.environments)}")
    raw = copy.deepcopy(params.raw)
    raw["environments"] = {env: raw["environments"][env]}
    for section in ("pretrain", "heads", "samples"):  # a section params.yaml leaves out has its defaults
        raw[section] = raw.get(section) or {}
    for section, key in PER_ENVIRONMENT:
        if isinstance(raw[section].get(key), dict):  # per environment: this one's entry alone
            raw[section][key] = {e: v for e, v in raw[section][key].items() if e == env}
    raw["pretrain"]["runs"], raw["policies"] = {}, {}
    raw.pop("openx", None)
    return Params.parse(merge_profile(raw, changes), source)


def render_profile(name: str, root: str | Path = ".") -> str:
    """The params.yaml that installs experiments/<name>.yaml, validated: a header naming its source, then its
    resolved parameters with every field spelt out (`resolved`), which parse back to the same Params."""
    root = Path(root)
    source = root / "experiments" / f"{name}.yaml"
    if not source.is_file():
        known = sorted(p.stem for p in (root / "experiments").glob("*.yaml"))
        raise FileNotFoundError(f"no profile {name!r}: {source} does not exist (profiles: {known})")
    chain = _sources(source)
    raw = _resolve(chain)
    if isinstance(raw, dict) and raw.get("profile") != name:  # a complete profile: its own label too
        label = raw.get("profile")
        raise ParamsError(f"params {source} profile: expected the profile's own name {name!r}, got {label!r}")
    files = [str(p.relative_to(root)) for p, _ in chain]
    how = files[0] if len(files) == 1 else f"{files[0]} merged onto {' onto '.join(files[1:])}"
    header = (
        f"# params.yaml as `vkt profile {name}` installs it: {how}.\n"
        "# Every setting is spelt out, a default of code written as its value. DVC reads this file; the profiles\n"
        "# live in experiments/: edit them there, then install again (an edit here, such as `dvc exp run\n"
        "# --set-param` makes, lasts until the next install). `vkt profile default` (or `git checkout params.yaml`)\n"
        "# restores the default.\n\n"
    )
    return header + yaml.safe_dump(
        resolved(Params.parse(raw, str(source))), sort_keys=False, default_flow_style=None, width=120
    )


def install_profile(name: str, root: str | Path = ".") -> Path:
    """Validate experiments/<name>.yaml and write it over params.yaml, complete (atomically): `render_profile`."""
    root = Path(root)
    text = render_profile(name, root)
    target = root / INSTALLED
    with atomic_write(target) as f:
        f.write(text)
    return target
