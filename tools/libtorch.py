#!/usr/bin/env python3
"""Installs libtorch 2.11.0 for unbolt, once, and links it into the repository.

tch 0.24 binds libtorch 2.11.0. The PyTorch 2.11.0 wheel on PyPI carries that libtorch
(CUDA 13 build; it runs on CPU too), so this script installs the wheel with pip into a
cache outside the repository and points the link `.libtorch` at its `torch` package,
which `.cargo/config.toml` hands to the build as LIBTORCH.

  cache:     $UNBOLT_CACHE, else $XDG_CACHE_HOME/unbolt, else ~/.cache/unbolt
  install:   <cache>/torch-2.11.0   (about 4.6 GB with the CUDA libraries)
  override:  UNBOLT_LIBTORCH=DIR    use an existing libtorch 2.11.0 instead (a directory
             with lib/ and include/, e.g. the `torch` package of a Python that already
             has torch 2.11.0); nothing is installed then.

Running it again is cheap: a finished install is recognised by its stamp file.
Prints the libtorch directory on stdout; messages go to stderr.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

TORCH_VERSION = "2.11.0"
REPO = Path(__file__).resolve().parent.parent
LINK = REPO / ".libtorch"


def say(msg: str) -> None:
    print(f"[libtorch] {msg}", file=sys.stderr, flush=True)


def cache_dir() -> Path:
    if os.environ.get("UNBOLT_CACHE"):
        return Path(os.environ["UNBOLT_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "unbolt"


def check_libtorch(torch_dir: Path) -> None:
    """Fails unless torch_dir holds a libtorch of the pinned version."""
    lib = torch_dir / "lib" / "libtorch.so"
    header = torch_dir / "include" / "torch" / "csrc" / "api" / "include" / "torch" / "torch.h"
    for needed in (lib, header):
        if not needed.exists():
            sys.exit(f"[libtorch] error: {torch_dir} is not a libtorch directory: {needed} is missing")
    version = None
    for candidate in (torch_dir / "build-version", torch_dir / "version.py"):
        if candidate.exists():
            text = candidate.read_text()
            for line in text.splitlines():
                line = line.strip()
                if line.startswith("__version__"):
                    version = line.split("=", 1)[1].strip().strip("'\"")
                    break
                if candidate.name == "build-version" and line:
                    version = line
                    break
        if version:
            break
    if version is None:
        sys.exit(f"[libtorch] error: cannot tell the version of the libtorch in {torch_dir}")
    if version.split("+")[0] != TORCH_VERSION:
        sys.exit(f"[libtorch] error: {torch_dir} has libtorch {version}; unbolt needs {TORCH_VERSION}")


def install(target: Path) -> None:
    stamp = target / ".unbolt-complete"
    if stamp.exists():
        return
    partial = target.with_name(target.name + ".partial")
    say(f"installing PyTorch {TORCH_VERSION} from PyPI into {target}")
    say("this happens once; it downloads about 3 GB and takes about 4.6 GB on disk (libtorch with its CUDA libraries)")
    if partial.exists():
        shutil.rmtree(partial)
    target.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "install", "--disable-pip-version-check", "--no-input",
           "--no-warn-script-location", "--target", str(partial), f"torch=={TORCH_VERSION}"]
    result = subprocess.run(cmd, stdout=sys.stderr)
    if result.returncode != 0:
        sys.exit(f"[libtorch] error: pip could not install torch=={TORCH_VERSION} (exit {result.returncode}); nothing was left in {target}")
    check_libtorch(partial / "torch")
    if target.exists():
        shutil.rmtree(target)
    partial.rename(target)
    stamp.write_text(f"torch=={TORCH_VERSION}\n")
    say(f"installed PyTorch {TORCH_VERSION} in {target}")


def link(torch_dir: Path) -> None:
    if LINK.is_symlink() and Path(os.readlink(LINK)) == torch_dir:
        return
    if LINK.exists() and not LINK.is_symlink():
        sys.exit(f"[libtorch] error: {LINK} exists and is not a link; remove it and run again")
    tmp = LINK.with_name(".libtorch.tmp")
    if tmp.is_symlink() or tmp.exists():
        tmp.unlink()
    tmp.symlink_to(torch_dir)
    tmp.replace(LINK)
    say(f"linked {LINK} -> {torch_dir}")


def main() -> None:
    override = os.environ.get("UNBOLT_LIBTORCH")
    if override:
        torch_dir = Path(override).resolve()
        check_libtorch(torch_dir)
    else:
        target = cache_dir() / f"torch-{TORCH_VERSION}"
        install(target)
        torch_dir = target / "torch"
    link(torch_dir)
    print(torch_dir)


if __name__ == "__main__":
    main()
