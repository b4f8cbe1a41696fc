"""Compile the sim's arithmetic-heavy modules (sim/native.py ``MODULES``) with mypyc into build/sim-native/.

    python scripts/build_sim_native.py            # build (about half a minute)
    python scripts/build_sim_native.py --if-stale # only when a source changed since the last build
    python scripts/build_sim_native.py --clean    # remove the build: the sim imports its sources

The sources stay the modules that run when there is no current build (sim/native.py); this only makes them faster.
Needs a C compiler; mypyc comes with mypy (the dev extra).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ["SPERO_SIM_NATIVE"] = "0"  # this process reads the sources, whatever is built

from sim import native


def build() -> None:
    from mypyc.build import mypycify  # build-time only
    from setuptools import setup

    hashes = native.source_hashes()
    paths = [str(native.source_path(m)) for m in native.MODULES]
    # every float operation as written, in its order: no fused multiply-add (the flights must not move)
    os.environ["CFLAGS"] = (os.environ.get("CFLAGS", "") + " -ffp-contract=off").strip()
    shutil.rmtree(native.BUILD_DIR, ignore_errors=True)
    native.BUILD_DIR.mkdir(parents=True)
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="spero-native-") as tmp:
        os.chdir(tmp)  # no project pyproject.toml in sight of setuptools (it is not a setuptools build)
        try:
            sys.path.insert(0, str(native.ROOT))
            exts = mypycify(paths, opt_level="3", target_dir=str(Path(tmp) / "c"))
            setup(
                name="spero-sim-native",
                ext_modules=exts,
                script_args=["-q", "build_ext", "--build-lib", str(native.LIB_DIR), "--build-temp", f"{tmp}/o"],
            )
        finally:
            os.chdir(cwd)
    if native.source_hashes() != hashes:
        shutil.rmtree(native.BUILD_DIR, ignore_errors=True)
        raise SystemExit("a source changed during the build: run it again")
    native.MANIFEST.write_text(json.dumps({"interpreter": native.interpreter_tag(), "sources": hashes}, indent=1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("--if-stale", action="store_true", help="build only when the build is missing or stale")
    ap.add_argument("--clean", action="store_true", help="remove the build")
    args = ap.parse_args(argv)
    if args.clean:
        shutil.rmtree(native.BUILD_DIR, ignore_errors=True)
        return 0
    os.environ.pop("SPERO_SIM_NATIVE")
    why = native._check()
    if args.if_stale and not why:
        return 0
    print(f"compiling {', '.join(native.MODULES)} with mypyc ({why or 'rebuild'}) ...", file=sys.stderr)
    build()
    print(f"sim native modules: {native._check() or 'current'} in {native.BUILD_DIR}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
