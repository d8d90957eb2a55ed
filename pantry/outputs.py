"""Output folders that pantry owns, each committed whole.

Every stage (generate, train, evaluate, rollout, report, reproduce) writes its
output folder OUT the same way:

    existing = check_out(cfg.out, "train")           # None, or the manifest OUT holds
    if existing and existing.config == content:      # the stage's own "up to date" test
        return ...
    with commit_output(cfg.out, "train", overwrite=cfg.overwrite, config=content) as staging:
        ...write every file under `staging`...
    # OUT now holds the new output, whole, with its manifest

The rules:

- OUT must be absent, an empty folder, or an output of the same stage that pantry
  wrote (it holds `.pantry-output.json`, the manifest naming the stage, the config
  and every file written). Anything else (a user's folder, another stage's output,
  an output with files the manifest does not list) is refused before any work, with
  or without `overwrite=true`, and nothing in it is touched.
- An output made with another config is replaced only with `overwrite=true`; one
  made with the same config may be refreshed (the stage decides it is stale).
- The new output is built in the hidden sibling `.<name>.pantry-staging` and the
  manifest is written last, so a staging folder without one is unfinished. It then
  trades places with OUT in one `renameat2(RENAME_EXCHANGE)` where the file system
  has it; elsewhere OUT moves to `.<name>.pantry-old` and staging moves in (two
  renames; `locate` and the next writer finish or undo a swap cut between them).
  The old output goes with everything nested in it (a run's eval/ and rollouts).
- A staging folder left by a killed run is removed by the next writer, unless its
  owner process is still alive, or the stage resumes it (`resume=True`: train keeps
  its checkpoints there, so a killed run resumes yet never reads as finished).

Readers call `read_output(path, stage)`: it names the folder that holds the whole
output (OUT, or during a cut two-rename swap the side that is whole) or raises one
line saying why `path` is not a finished output.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from pantry import __version__, keys
from pantry.atomic import PARTIAL_TAG, write_bytes
from pantry.errors import OutputBusy, PantryError

FORMAT = "pantry-output-1"
STAGES = ("generate", "train", "evaluate", "rollout", "report", "reproduce")
STAGING_TAG = ".pantry-staging"
OLD_TAG = ".pantry-old"
OWNER_FILE = ".pantry-owner"  # in a staging folder: the pid writing it, flock-ed while it writes
# What pantry's own temporaries look like, exactly: a hidden `.<name>.partial-<pid>` file
# (pantry.atomic), a hidden `.<name>.pantry-staging` or `.<name>.pantry-old` folder. A user's
# `notes.partial-1` or `x.pantry-old` is theirs, counted and never removed.
_PARTIAL_RE = re.compile(r"^\..+" + re.escape(PARTIAL_TAG) + r"\d+$")
_FOLDER_RE = re.compile(r"^\..+(" + re.escape(STAGING_TAG) + "|" + re.escape(OLD_TAG) + ")$")
NAME_MAX = 255 - len(f".{STAGING_TAG}")  # room for the hidden staging sibling, the longest name
# Outputs that may sit inside another stage's output, and go with it when it is replaced:
# a run's evaluations and rollouts (derived from its checkpoint), a reproduce folder's all.
NESTED = {"train": ("evaluate", "rollout"), "reproduce": STAGES}

# Tests set this to a function that raises at a named point, to stand in for a kill
# (the windows are too narrow for a timer). Points: "staged" (manifest written,
# nothing renamed yet), "exchanged" (after the atomic swap, old not yet removed),
# "moved_aside" (two-rename swap: OUT moved to .old), "moved_in" (staging renamed to
# OUT, .old not yet removed).
kill_hook: Callable[[str], None] | None = None
# Tests set this to False to exercise the two-rename swap on file systems that have
# RENAME_EXCHANGE.
use_exchange = True


def _at(point: str) -> None:
    if kill_hook is not None:
        kill_hook(point)


@dataclass
class Manifest:
    """What `.pantry-output.json` says about the folder it sits in."""

    stage: str
    files: list[str]  # relative '/'-separated paths, sorted; nested outputs not included
    config: dict | None = None  # what the stage compares to decide "same output"
    extra: dict = field(default_factory=dict)  # stage-specific facts (e.g. data fingerprints)
    legacy: bool = False  # a dataset written before manifests existed
    sha256: dict[str, str] = field(default_factory=dict)  # file -> digest (none in older manifests)

    def to_json(self) -> str:
        body = {
            "format": FORMAT,
            "stage": self.stage,
            "pantry_version": __version__,
            "config": self.config,
            "files": self.files,
            **({"extra": self.extra} if self.extra else {}),
            **({"sha256": self.sha256} if self.sha256 else {}),
        }
        return strict_json(body)


def strict_json(obj: object) -> str:
    """JSON that every strict reader accepts: non-finite floats become null, keys sorted."""
    return json.dumps(_finite(obj), indent=2, sort_keys=True, allow_nan=False) + "\n"


def _finite(obj: object) -> object:
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float("inf"), float("-inf")) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def out_path(out: str | Path, what: str = "out") -> Path:
    """`out` as a Path; an empty one is an error rather than the current folder."""
    if out is None or str(out).strip() == "":
        raise PantryError(f"{what} must name a folder, got an empty path")
    return Path(out)


def writable_path(out: str | Path, what: str = "out") -> Path:
    """`out` as a Path a stage may write, refused in one line when no output could live there.

    Besides an empty path: `.`, `..` or `/` (an output replaces its folder whole, so it
    needs a folder of its own with a parent to stage beside it), a symlink (the swap
    would replace the link, not its target), a name too long for its staging sibling.
    """
    path = out_path(out, what)
    shown = f"{what}={str(out)!r}"
    if path.name in ("", ".", ".."):
        raise PantryError(f"{shown} is not a folder of its own: name a new folder, e.g. {what}=results/x")
    too_long = [p for p in path.parts if len(os.fsencode(p)) > NAME_MAX]
    if too_long:
        raise PantryError(
            f"{what} has a name of {len(os.fsencode(too_long[0]))} bytes; at most {NAME_MAX} fit "
            "(with the hidden staging folder beside it)"
        )
    if path.is_symlink():
        raise PantryError(
            f"{shown} is a symlink (to {os.readlink(path)!r}); name the folder itself, "
            "so that replacing the output never replaces the link"
        )
    return path


def staging_path(out: str | Path) -> Path:
    out = Path(out)
    return out.with_name(f".{out.name}{STAGING_TAG}")


def _old_path(out: Path) -> Path:
    return out.with_name(f".{out.name}{OLD_TAG}")


def read_manifest(folder: str | Path) -> Manifest | None:
    """The manifest of `folder`; None when it has none; PantryError when it is malformed."""
    path = Path(folder) / keys.MANIFEST_FILE
    if not path.is_file():
        return None
    try:
        body = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise PantryError(f"{str(path)!r} is not a readable pantry manifest: {err}") from None
    if not isinstance(body, dict) or body.get("format") != FORMAT or body.get("stage") not in STAGES:
        raise PantryError(f"{str(path)!r} is not a pantry manifest (format {FORMAT!r} expected)")
    files = body.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise PantryError(f"{str(path)!r} is not a pantry manifest: no file list")
    extra = body.get("extra") if isinstance(body.get("extra"), dict) else {}
    digests = body.get("sha256") if isinstance(body.get("sha256"), dict) else {}
    return Manifest(body["stage"], files, body.get("config"), extra, sha256=digests)


def verify_files(
    folder: str | Path, manifest: Manifest, names: list[str] | None = None, what: str = ""
) -> None:
    """Check `names` (default: every file the manifest lists) against the manifest's digests.

    One line naming the first file that is missing or changed since pantry wrote it. A
    manifest from before digests were recorded checks nothing (its readers check content).
    """
    if not manifest.sha256:
        return
    folder = Path(folder)
    for name in manifest.files if names is None else names:
        recorded = manifest.sha256.get(name)
        if recorded is None:
            continue
        actual = _sha256(folder / name)
        where = what or f"output {str(folder)!r}"
        if actual is None:
            raise PantryError(f"{where}: {name} is missing, yet its manifest lists it")
        if actual != recorded:
            raise PantryError(
                f"{where}: {name} does not match the sha256 its {keys.MANIFEST_FILE} records (changed "
                "or corrupted since pantry wrote it); rerun the stage that made it"
            )


def _pantry_temporary(entry: Path) -> bool:
    """True for exactly pantry's own temporaries (see _PARTIAL_RE, _FOLDER_RE), never a user's file."""
    if entry.is_symlink():
        return False
    if entry.is_dir():
        return bool(_FOLDER_RE.match(entry.name))
    return bool(_PARTIAL_RE.match(entry.name))


def _legacy_dataset(folder: Path) -> Manifest | None:
    """A dataset written before manifests: its info.json, the files its sha256 names, its card."""
    for info_name in (keys.INFO_FILE, keys.OLD_LAYOUTS[1][2]):
        try:
            info = json.loads((folder / info_name).read_text())
            break
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
    else:
        return None
    digests = info.get("sha256") if isinstance(info, dict) else None
    if not isinstance(digests, dict) or not digests or "schema_version" not in info:
        return None
    if not all(_table_file(str(name)) for name in digests):
        return None  # an info.json that names other files is not a dataset's
    needed = {info_name, *map(str, digests)}
    present = {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}
    if not needed <= present or not present <= needed | {keys.CARD_FILE}:
        return None
    for name, digest in digests.items():  # and each file must be the one it names
        if _sha256(folder / name) != digest:
            return None
    config = info.get("config") if isinstance(info.get("config"), dict) else None
    return Manifest("generate", sorted(present), config, legacy=True)


def _table_file(name: str) -> bool:
    """A dataset table's file name, in any layout pantry has written."""
    old = {f for version in keys.OLD_LAYOUTS.values() for f in version[:2]}
    in_folder = name.startswith((f"{keys.NODES_DIR}/", f"{keys.GRAPHS_DIR}/")) and name.count("/") == 2
    return name in old or (in_folder and name.endswith(".parquet"))


def _sha256(path: Path) -> str | None:
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for chunk in iter(lambda: handle.read(1 << 20), b""):
                digest.update(chunk)
    except OSError:
        return None
    return digest.hexdigest()


def foreign_files(folder: Path, manifest: Manifest) -> list[str]:
    """Files under `folder` that neither its manifest nor a nested pantry output accounts for."""
    listed = set(manifest.files) | {keys.MANIFEST_FILE}
    nestable = NESTED.get(manifest.stage, ())
    found: list[str] = []

    def walk(directory: Path, prefix: str) -> None:
        for entry in sorted(directory.iterdir()):
            rel = f"{prefix}{entry.name}"
            if _pantry_temporary(entry):
                continue
            if entry.is_dir() and not entry.is_symlink():
                nested = read_manifest(entry)
                if nested is not None and nested.stage not in nestable:
                    found.append(f"{rel}/ (a pantry {nested.stage} output)")
                elif nested is not None:
                    found.extend(f"{rel}/{f}" for f in foreign_files(entry, nested))
                else:
                    walk(entry, f"{rel}/")
            elif rel not in listed:
                found.append(rel)

    walk(folder, "")
    return found


def settle(out: str | Path) -> None:
    """Tidy what a killed commit left beside `out`, so that `out` is the one whole output.

    A two-rename swap cut between its renames is completed (or undone when the new
    side is unfinished); `.old` is removed; a staging folder that holds a manifest
    is either a new output that never got swapped in or, after an exchange, the old
    one: neither is what readers see, so it goes too. An unfinished staging folder
    (no manifest) stays for its owner or for `resume`. Done under the parent folder's
    lock (`_swap_lock`), so never in the middle of another writer's swap.
    """
    out = Path(out)
    old, staging = _old_path(out), staging_path(out)
    if not old.exists() and not staging.exists():
        return
    with _swap_lock(out):
        if old.is_dir() and not old.is_symlink():
            if not out.exists():
                os.rename(staging if (staging / keys.MANIFEST_FILE).is_file() else old, out)
            if old.exists():
                shutil.rmtree(old)
        if (staging / keys.MANIFEST_FILE).is_file() and not staging.is_symlink():
            shutil.rmtree(staging)


def _tidy(out: Path) -> None:
    """settle(out) where the folder allows it: a reader's check in a read-only place changes nothing."""
    with contextlib.suppress(OSError):
        settle(out)


@contextlib.contextmanager
def _swap_lock(out: Path) -> Iterator[None]:
    """An exclusive flock on `out`'s parent folder while a swap or a settle runs (each is
    a few renames): the OS drops it when its holder dies, so a kill never leaves it held."""
    parent = out.parent if str(out.parent) else Path(".")
    try:
        fd = os.open(parent, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        yield  # no parent yet (nothing to swap with) or not a folder: the renames say so
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def locate(out: str | Path) -> Path:
    """Where the whole output of `out` is right now (read-only; see the module docstring)."""
    out = Path(out)
    old = _old_path(out)
    if out.exists() or not old.exists():
        return out
    staging = staging_path(out)
    return staging if (staging / keys.MANIFEST_FILE).is_file() else old


def check_out(out: str | Path, stage: str, what: str = "out") -> Manifest | None:
    """None if `out` is free (absent or empty), its manifest if it holds an output of `stage`.

    Raises one line, touching nothing, when it holds anything else.
    """
    out = writable_path(out, what)
    shown = f"{what}={str(out)!r}"
    if out.exists() and not out.is_dir():
        raise PantryError(f"{shown} exists and is not a folder")
    _tidy(out)  # a kill's leftovers go now, also when the stage then finds OUT up to date
    where = locate(out)
    if not where.exists():
        return None
    manifest = read_manifest(where)
    if manifest is None:
        entries = [e.name for e in sorted(where.iterdir()) if not _pantry_temporary(e)]
        if not entries:
            return None
        legacy = _legacy_dataset(where) if stage == "generate" else None
        if legacy is not None:
            return legacy
        listing = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        raise PantryError(
            f"{shown} holds files pantry did not write (no {keys.MANIFEST_FILE}: {listing}); "
            "refusing to write there, with or without overwrite=true: pick an empty or new folder"
        )
    if manifest.stage != stage:
        raise PantryError(
            f"{shown} holds a pantry {manifest.stage} output, not a {stage} output; "
            "write to a folder of its own"
        )
    foreign = foreign_files(where, manifest)
    if foreign:
        listing = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise PantryError(
            f"{shown} holds files its manifest does not list ({listing}); refusing to replace it, "
            "with or without overwrite=true: move them away first"
        )
    return manifest


def existing_folder(path: Path, what: str) -> Path:
    """The folder holding the whole output `path` names (see `locate`), which must be a folder."""
    where = locate(path)
    if not where.exists():
        raise PantryError(f"{what} {str(path)!r} does not exist")
    if not where.is_dir():
        raise PantryError(f"{what} {str(path)!r} is not a folder")
    return where


def read_output(path: str | Path, stage: str, what: str | None = None) -> tuple[Path, Manifest]:
    """(folder holding the whole output, its manifest) for a finished `stage` output at `path`."""
    what = what or stage
    path = out_path(path, what)
    where = existing_folder(path, what)
    manifest = read_manifest(where)
    if manifest is None:
        if staging_path(path).is_dir():
            raise PantryError(f"{what} {str(path)!r} is not finished (its staging folder is still there)")
        raise PantryError(
            f"{what} {str(path)!r} is not a finished pantry {stage} output (no {keys.MANIFEST_FILE})"
        )
    if manifest.stage != stage:
        raise PantryError(f"{what} {str(path)!r} is a pantry {manifest.stage} output, not a {stage} output")
    return where, manifest


def _owner_alive(staging: Path) -> int | str | None:
    """The pid of another live process writing `staging`, if any.

    The writer holds an flock on the staging folder's owner file for as long as it
    writes; the OS releases it when the writer ends in any way, so a recorded pid that
    some other process now has (pids are reused) never reads as a live writer.
    """
    owner = staging / OWNER_FILE
    try:
        fd = os.open(owner, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        try:
            return int(owner.read_text().strip())
        except (OSError, ValueError):
            return "unknown"
    except OSError:
        return None
    finally:
        os.close(fd)
    return None


def _claim(staging: Path) -> int:
    """Write this process's pid into `staging`'s owner file and hold its flock: the open fd."""
    fd = os.open(staging / OWNER_FILE, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.write(fd, f"{os.getpid()}\n".encode())
    except OSError:
        os.close(fd)
        raise
    return fd


def _listing(folder: Path) -> list[str]:
    """Every file under a freshly built output, except nested outputs (their own manifests)."""
    files: list[str] = []
    for entry in sorted(folder.rglob("*")):
        if entry.is_file() and entry.name != keys.MANIFEST_FILE:
            rel = entry.relative_to(folder)
            if not any((folder / Path(*rel.parts[:i]) / keys.MANIFEST_FILE).is_file()
                       for i in range(1, len(rel.parts))):  # fmt: skip
                files.append(rel.as_posix())
    return files


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2); False where that is not available."""
    if not use_exchange:
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    done = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return done == 0


def _swap_in(staging: Path, out: Path) -> None:
    if not out.exists():
        os.rename(staging, out)
        return
    if _exchange(staging, out):
        _at("exchanged")
        shutil.rmtree(staging)
        return
    old = _old_path(out)
    os.rename(out, old)
    _at("moved_aside")
    os.rename(staging, out)
    _at("moved_in")
    shutil.rmtree(old)


@contextlib.contextmanager
def commit_output(
    out: str | Path,
    stage: str,
    *,
    overwrite: bool,
    config: dict | None = None,
    extra: dict | None = None,
    resume: bool = False,
    resumable: bool = False,
    what: str = "out",
) -> Iterator[Path]:
    """Yield the staging folder for `stage`'s new output; on success it replaces `out` whole.

    `overwrite` allows replacing an output made with another `config`. With `resume`,
    a staging folder a killed run of this stage left behind is kept and handed back
    as is (train continues from its checkpoint); otherwise it is emptied. If the block
    raises, `out` is untouched and the staging folder is removed, unless `resumable`
    (train: its checkpoints stay there for `resume=true`).
    """
    out = writable_path(out, what)
    existing = check_out(out, stage, what)
    if existing is not None and not overwrite and existing.config != config:
        raise PantryError(
            f"{what}={str(out)!r} already holds a {stage} output made with another config; "
            "pass overwrite=true to replace it"
        )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PantryError(f"cannot create {what}={str(out)!r}: {err.strerror or err}") from None
    try:
        settle(out)
    except OSError as err:
        raise PantryError(f"cannot write {what}={str(out)!r}: {err.strerror or err}") from None
    if not os.access(out.parent, os.W_OK):
        raise PantryError(f"cannot write {what}={str(out)!r}: {str(out.parent)!r} is not writable")
    staging = staging_path(out)
    other = _owner_alive(staging) if staging.exists() else None
    if other is not None:
        raise OutputBusy(f"another pantry process (pid {other}) is writing {what}={str(out)!r} right now")
    try:
        if staging.exists() and not resume:
            shutil.rmtree(staging)
        staging.mkdir(exist_ok=True)
        (staging / keys.MANIFEST_FILE).unlink(missing_ok=True)  # a resumed staging is unfinished again
        owner = _claim(staging)
    except OSError as err:
        raise PantryError(f"cannot create {what}={str(out)!r}: {err.strerror or err}") from None
    try:
        try:
            yield staging
        except BaseException as err:
            if not resumable:
                shutil.rmtree(staging, ignore_errors=True)
            disk = disk_error(err)
            if disk is not None:
                raise PantryError(
                    f"cannot write {what}={str(out)!r}: {disk} (the disk is full or a file size "
                    "limit was hit); any earlier output there is untouched"
                ) from None
            raise
        # No handlers from here on: a kill at any point leaves what the next run can settle.
        with _swap_lock(out):
            (staging / OWNER_FILE).unlink()
            files = _listing(staging)
            digests = {name: _sha256(staging / name) for name in files}
            manifest = Manifest(stage, files, config, extra or {}, sha256=digests)
            try:
                write_bytes(staging / keys.MANIFEST_FILE, manifest.to_json().encode())  # last: marks it whole
            except PantryError:
                shutil.rmtree(staging, ignore_errors=True)
                raise
            _at("staged")
            _swap_in(staging, out)
    finally:
        os.close(owner)


_DISK_ERRNOS = {errno.EFBIG, errno.ENOSPC, errno.EDQUOT}
# the same, as other writers word it (the MCAP writer reports its first failed write so)
_DISK_WORDS = (
    "File too large",
    "No space left on device",
    "Disk quota exceeded",
    "after a write method failed",
)


def disk_error(err: BaseException | None) -> str | None:
    """What to say when `err` (or an error it wraps, e.g. an MCAP writer's) is a full disk or
    a file size limit; None for any other error, which stays as it is."""
    seen = 0
    while err is not None and seen < 8:
        if isinstance(err, OSError) and err.errno in _DISK_ERRNOS:
            return err.strerror or str(err)
        text = str(err)
        for words in _DISK_WORDS:
            if words in text:
                return "a write failed" if words == _DISK_WORDS[-1] else words
        err, seen = err.__cause__ or err.__context__, seen + 1
    return None


def claim_folder(
    out: str | Path, stage: str, config: dict | None = None, files: tuple[str, ...] = ()
) -> Path:
    """Claim `out` for a stage that fills it over time with nested outputs (reproduce).

    The manifest is written at once, so a killed run's folder is still recognised as
    pantry's by the next one; `files` are the stage's own top-level files.
    """
    out = out_path(out)
    check_out(out, stage)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PantryError(f"cannot create out={str(out)!r}: {err.strerror or err}") from None
    write_bytes(out / keys.MANIFEST_FILE, Manifest(stage, sorted(files), config).to_json().encode())
    return out
