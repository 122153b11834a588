"""Build the Blender extension zip: the add-on with the DCC core inside as a pure-Python wheel.

Standard library only, and byte for byte the same output for the same sources (fixed dates and
modes, sorted entries), so a zip's digest names its sources::

    python dcc/blender/build.py [--out build/blender]   # prints the zip's path

Install the zip in Blender with Edit > Preferences > Get Extensions > Install from Disk.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import re
import sys
import tomllib
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ADDON = HERE / "a2r_blender"
CORE = HERE.parent / "a2r_dcc"
DEFAULT_OUT = HERE.parents[1] / "build" / "blender"
_EPOCH = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip can hold


def _sources(folder: Path) -> list[Path]:
    """The files to ship from ``folder``, sorted: everything but caches."""
    return sorted(p for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc")


def _write_zip(path: Path, entries: list[tuple[str, bytes]]) -> None:
    """A zip of ``entries`` (name, bytes) in name order with no dates, modes or owners of this machine."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # unix, so the mode below is read
            info.external_attr = 0o644 << 16
            archive.writestr(info, data, compresslevel=9)


def core_version() -> str:
    """The DCC core's ``__version__``, read from its source (the core is not imported here)."""
    match = re.search(r'^__version__ = "([^"]+)"', (CORE / "__init__.py").read_text(encoding="utf-8"), re.M)
    if not match:
        raise SystemExit(f"{CORE / '__init__.py'}: no __version__ line")
    return match[1]


def _digest(data: bytes) -> str:
    return "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def build_wheel(out: Path) -> Path:
    """The core as ``a2r_dcc-<version>-py3-none-any.whl`` in ``out`` (METADATA, WHEEL and a sha256 RECORD)."""
    version = core_version()
    info = f"a2r_dcc-{version}.dist-info"
    # the core's own modules; a DCC's package beside them (a2r_dcc/maya) ships with its own tool
    entries = [(f"a2r_dcc/{p.name}", p.read_bytes()) for p in sorted(CORE.glob("*.py"))]
    entries.append(
        (
            f"{info}/METADATA",
            (
                "Metadata-Version: 2.1\nName: a2r_dcc\n"
                f"Version: {version}\n"
                "Summary: The Audio2Rig DCC core: a2r.keys/1, controller names, edit plans, retakes, deliveries\n"
                "Requires-Python: >=3.11\n"
            ).encode(),
        )
    )
    entries.append(
        (
            f"{info}/WHEEL",
            b"Wheel-Version: 1.0\nGenerator: dcc/blender/build.py\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
        )
    )
    record = "".join(f"{name},{_digest(data)},{len(data)}\n" for name, data in sorted(entries))
    entries.append((f"{info}/RECORD", (record + f"{info}/RECORD,,\n").encode()))
    path = out / f"a2r_dcc-{version}-py3-none-any.whl"
    _write_zip(path, entries)
    return path


def build(out: Path = DEFAULT_OUT) -> Path:
    """The core's wheel and the extension zip ``audio2rig-<version>.zip`` in ``out``; returns the zip."""
    manifest = tomllib.loads((ADDON / "blender_manifest.toml").read_text(encoding="utf-8"))
    wheel = build_wheel(out)
    wanted = f"./wheels/{wheel.name}"
    if manifest.get("wheels") != [wanted]:
        raise SystemExit(f"{ADDON / 'blender_manifest.toml'}: wheels must be [{wanted!r}] for the core's version")
    entries = [(p.relative_to(ADDON).as_posix(), p.read_bytes()) for p in _sources(ADDON)]
    entries.append((f"wheels/{wheel.name}", wheel.read_bytes()))
    path = out / f"{manifest['id']}-{manifest['version']}.zip"
    _write_zip(path, entries)
    return path


def main(argv: list[str] | None = None) -> int:
    """Build, print the zip's path."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (default: build/blender)")
    print(build(parser.parse_args(argv).out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
