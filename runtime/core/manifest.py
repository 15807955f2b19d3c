"""Read and verify a generated folder's ``manifest.json`` and the sources it lists.

The manifest is the contract between ``armgen derive`` and the runtime: the
robot, its functions and shapes, its model (joint limits, geometry) and the
sha256 of every generated file. It carries ``manifest_sha256``, the sha256 of
its own canonical JSON without that key, so a damaged or hand-edited manifest
(joint limits changed by hand, say) is refused with one clear error instead of
being used. Each generated source is checked against its sha256 and must carry
the manifest's ``inputs sha256`` in its stamp, which ties the sources to the
model they were derived from.

``armgen derive`` holds ``.<name>.armgen-derive.lock`` (exclusive) beside the
folder while it writes it; ``settled`` waits for that (shared) so a load during a derive
sees one generation, never a mix.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

# armgen.derive.emit takes the same lock through derive_lock_path (the runtime never imports derive).
DERIVE_LOCK = ".armgen-derive.lock"


def derive_lock_path(gen_dir: Path) -> Path:
    """``<parent>/.<name>.armgen-derive.lock``: where ``armgen derive`` locks the folder ``<parent>/<name>``."""
    folder = gen_dir.resolve()  # "." or "gen/arm/.." name the folder too
    return folder.parent / f".{folder.name}{DERIVE_LOCK}"
# A file a manifest lists: a plain name in the folder itself, never a path (../x, /etc/x).
PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
# What the runtime reads from a manifest, with the JSON type each must have.
REQUIRED = {"robot": str, "dof": int, "python_module": str, "functions": list, "model": dict, "files": dict,
            "inputs_sha256": str, "manifest_sha256": str}


class ManifestError(RuntimeError):
    """A generated folder's manifest or sources are missing, damaged or edited by hand."""


def canonical_sha256(manifest: dict[str, Any]) -> str:
    """sha256 of the manifest's canonical JSON, without its own ``manifest_sha256`` (as derive writes it)."""
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def read(gen_dir: Path) -> tuple[bytes, dict[str, Any]]:
    """The manifest's bytes and data, verified (structure and ``manifest_sha256``).

    Raises:
        ManifestError: missing, not JSON, lacking keys, or not matching its hash.
    """
    path = gen_dir / "manifest.json"
    regenerate = "regenerate the folder with `armgen derive`"
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ManifestError(f"{path}: cannot read the manifest ({exc.strerror})") from None
    try:
        manifest = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ManifestError(f"{path}: not a JSON manifest ({exc}): {regenerate}") from None
    if not isinstance(manifest, dict):
        raise ManifestError(f"{path}: expected a JSON object, got {type(manifest).__name__}: {regenerate}")
    for key, kind in REQUIRED.items():
        if key not in manifest:
            raise ManifestError(f"{path}: {key}: missing (a manifest from an older armgen, or damaged): {regenerate}")
        if not isinstance(manifest[key], kind) or isinstance(manifest[key], bool):
            raise ManifestError(f"{path}: {key}: expected a JSON {kind.__name__}, got "
                                f"{type(manifest[key]).__name__}: {regenerate}")
    bad = sorted(repr(n) for n in manifest["files"] if not PLAIN_NAME.fullmatch(n))
    if bad:
        raise ManifestError(f"{path}: files: expected plain file names in this folder, got {', '.join(bad)}: "
                            f"{regenerate}")
    if canonical_sha256(manifest) != manifest["manifest_sha256"]:
        raise ManifestError(f"{path}: does not match its manifest_sha256 (edited by hand, or damaged); "
                            f"a manifest is derive's output, not a settings file: {regenerate}")
    return data, manifest


def sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def verify_sources(gen_dir: Path, manifest: dict[str, Any]) -> None:
    """Every file the manifest lists is present, unchanged (sha256) and stamped with its inputs sha256.

    Raises:
        ManifestError: a listed file is missing, differs from its manifest, or is of another derivation.
    """
    stamp = f"inputs sha256: {manifest['inputs_sha256']}".encode()
    for name, digest in manifest["files"].items():
        path = gen_dir / name
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise ManifestError(f"{path}: listed in the manifest but missing: run `armgen derive`") from None
        except OSError as exc:
            raise ManifestError(f"{path}: cannot read it ({exc.strerror})") from None
        if hashlib.sha256(data).hexdigest() != digest:
            raise ManifestError(f"{path} does not match its manifest (edited by hand?): run `armgen derive`")
        if stamp not in data:
            raise ManifestError(f"{path}: its stamp is not the manifest's inputs sha256 (a file of another "
                                f"derivation): run `armgen derive`")


@contextlib.contextmanager
def settled(gen_dir: Path) -> Iterator[None]:
    """While the body runs, no ``armgen derive`` writes ``gen_dir`` (waits for one in progress).

    A folder that derive never wrote (no lock file), or one this process cannot open, needs no wait.
    """
    from .build import locked  # build imports this module

    lock = derive_lock_path(gen_dir)
    try:
        with open(lock):
            pass
    except OSError:
        yield
        return
    with locked(lock, f"armgen derive to finish writing {gen_dir}", shared=True):
        yield
