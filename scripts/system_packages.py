"""What `make setup` needs from outside pip, and installs it where it can: the Makefile runs this first.

Usage: python3 scripts/system_packages.py [install|report]

On Debian (dpkg-query and apt-get on PATH), as root or with sudo that needs no password, `install` (the default)
apt-gets every Debian package below that is missing. Then, on any system, each need is looked up the way it is
loaded (the dynamic loader's cache and LD_LIBRARY_PATH for a library, PATH for a program), and whatever is still
missing is named with what it is for. `report` only looks. Either way this exits 0: a missing need fails only
what uses it, so setup goes on.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import shutil
import subprocess


@dataclasses.dataclass(frozen=True)
class Need:
    name: str
    purpose: str
    libraries: tuple[str, ...] = ()  # each as lib<name>.so*; "A|B" takes either
    programs: tuple[str, ...] = ()
    tex_files: tuple[str, ...] = ()
    debian: tuple[str, ...] = ()


NEEDS = (
    Need(
        "OSMesa (libOSMesa)",
        "MuJoCo rendering with MUJOCO_GL=osmesa, the default (software, any node); or set MUJOCO_GL=egl",
        libraries=("OSMesa",),
        debian=("libosmesa6",),
    ),
    Need(
        "EGL and OpenGL (libEGL, libOpenGL or libGL)",
        "MuJoCo rendering with MUJOCO_GL=egl: a GPU node's NVIDIA driver provides them; Mesa's libEGL_mesa and "
        "swrast DRI driver render in software",
        libraries=("EGL", "OpenGL|GL"),
        debian=("libegl1", "libgl1", "libegl-mesa0", "libgl1-mesa-dri"),
    ),
    Need(
        "pdflatex with booktabs (TeX Live)",
        "tests/pipeline/test_latex_tables.py alone (it compiles every generated table)",
        programs=("pdflatex", "kpsewhich"),
        tex_files=("booktabs.sty",),
        debian=("texlive-latex-recommended",),
    ),
)


def loader_cache() -> str:
    """The dynamic loader's cache (`ldconfig -p`), or "" where there is no ldconfig."""
    ldconfig = shutil.which("ldconfig", path=os.environ.get("PATH", "") + ":/sbin:/usr/sbin")
    if ldconfig is None:
        return ""
    return subprocess.run([ldconfig, "-p"], capture_output=True, text=True).stdout


def has_library(name: str, cache: str) -> bool:
    if re.search(rf"^\s*lib{re.escape(name)}\.so[.\s]", cache, re.MULTILINE):
        return True
    folders = [f for f in os.environ.get("LD_LIBRARY_PATH", "").split(":") if os.path.isdir(f)]
    return any(entry.startswith(f"lib{name}.so") for folder in folders for entry in os.listdir(folder))


def has_tex_file(name: str) -> bool:
    found = subprocess.run(["kpsewhich", name], capture_output=True, text=True)
    return found.returncode == 0 and bool(found.stdout.strip())


def is_met(need: Need, cache: str) -> bool:
    return (
        all(any(has_library(n, cache) for n in names.split("|")) for names in need.libraries)
        and all(shutil.which(p) for p in need.programs)
        and all(has_tex_file(f) for f in need.tex_files)
    )


def missing_debian_packages() -> list[str]:
    packages = [p for need in NEEDS for p in need.debian]
    status = subprocess.run(
        ["dpkg-query", "-W", "-f=${Package} ${Status}\n", *packages], capture_output=True, text=True
    ).stdout
    installed = {line.split()[0] for line in status.splitlines() if line.endswith(" ok installed")}
    return [p for p in packages if p not in installed]


def privilege() -> list[str] | None:
    """The prefix that runs apt-get as root: none for root, `sudo -n` where it needs no password, else None."""
    if os.geteuid() == 0:
        return []
    if shutil.which("sudo") and subprocess.run(["sudo", "-n", "true"], capture_output=True).returncode == 0:
        return ["sudo", "-n"]
    return None


def install_debian_packages() -> None:
    if not (shutil.which("dpkg-query") and shutil.which("apt-get")):
        return
    missing = missing_debian_packages()
    if not missing:
        return
    prefix = privilege()
    if prefix is None:
        print(f"not root and no password-less sudo: not installing Debian packages {' '.join(missing)}")
        return
    print(f"installing Debian packages: {' '.join(missing)}", flush=True)
    quiet = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    update = subprocess.run([*prefix, "apt-get", "update", "-qq"], env=quiet)
    install = update.returncode == 0 and subprocess.run(
        [*prefix, "apt-get", "install", "-y", "-qq", *missing], env=quiet, stdout=subprocess.DEVNULL
    )
    if not install or install.returncode != 0:
        print("apt-get failed: going on without them")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", nargs="?", default="install", choices=("install", "report"))
    if parser.parse_args().mode == "install":
        install_debian_packages()
    cache = loader_cache()
    missing = [need for need in NEEDS if not is_met(need, cache)]
    for need in missing:
        print(f"missing: {need.name}, for {need.purpose} (Debian: {' '.join(need.debian)})")
    if missing:
        print("setup goes on without them: only what uses them fails")


if __name__ == "__main__":
    main()
