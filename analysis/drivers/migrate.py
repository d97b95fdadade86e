"""Give run folders and committed packings the identity and the key of the current rule.

    silo-analysis migrate [--runs results/runs] [--packings results/packings] [--dry-run]

A run folder written before run identities were stored gets ``identity`` in its ``meta.json``
(from its parameters: ``yade_scripts.contract.identity``) and the name ``SiloParams.name`` gives
it (a folder named by its parameters gains the identity's suffix; an explicit ``run_name`` stays);
a committed packing whose key was formed by an older rule is renamed to its key now, its note
saying so, and the runs that used it point at the new name.  Grain positions, radii and every
number a run measured are left as they are.  Idempotent: a second pass changes nothing.

Exit status: 0 done, 2 a folder or file that cannot be read or would land on another one.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import warnings

import numpy as np

from yade_scripts.contract import identity, schema
from yade_scripts.contract.params import SiloParams
from yade_scripts.contract.runfiles import atomic_write_bytes, atomic_write_text, npz_bytes

from analysis.drivers import prog
from analysis.paths import PACKINGS, REPO, RUNS


class Refused(Exception):
    pass


def _params(values: dict) -> SiloParams:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return SiloParams.from_dict(values)


def migrate_packings(folder: str, dry_run: bool = False) -> dict:
    """{old key: new key} of the committed packings under ``folder`` whose key changed (renamed)."""
    renamed = {}
    for path in sorted(glob.glob(os.path.join(folder, "packing-*.npz"))):
        old = os.path.basename(path)[len("packing-"):-len(".npz")]
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            note = json.loads(str(arrays["note"]))
            new = _params(note["parameters"]).packing_key()
        except (OSError, ValueError, KeyError) as exc:
            raise Refused(f"{path}: not a readable packing file ({exc})") from None
        if new == old:
            continue
        target = os.path.join(folder, f"packing-{new}.npz")
        if os.path.exists(target):
            raise Refused(f"{path}: its key is now {new}, and {target} exists")
        note = dict(note, packing_key=new, key_before=old)
        arrays["note"] = np.array(json.dumps(note))
        renamed[old] = new
        print(f"[migrate] packing {old} -> {new}")
        if not dry_run:
            atomic_write_bytes(target, npz_bytes(arrays))
            os.remove(path)
    return renamed


def migrated_meta(meta: dict, keys: dict) -> dict:
    """``meta`` with its identity, name and packing key of the current rule (key order kept, ``identity``
    after ``run_name``)."""
    p = _params(meta["parameters"])
    entry = identity.of_meta(dict(meta, identity=None))
    out = {}
    for k, v in meta.items():
        if k == "identity":
            continue
        out[k] = v
        if k == "run_name":
            out[k] = p.name
            out["identity"] = entry
    derived = dict(out.get("derived") or {})
    before = derived.get("packing_key")
    if before:
        derived["packing_key"] = p.packing_key()
        out["derived"] = derived
    if isinstance(out.get("packing_file"), str):
        # the run's own old key (a second pass, after the packings were renamed, still finds it)
        for old, new in ({before: p.packing_key()} if before else keys).items():
            out["packing_file"] = out["packing_file"].replace(old, new)
    return out


def migrate_runs(root: str, keys: dict, dry_run: bool = False) -> list:
    """(old folder, new folder) of every run folder under ``root`` (renamed where its name changed)."""
    moves = []
    for meta_path in sorted(glob.glob(os.path.join(root, "*", schema.META))):
        folder = os.path.dirname(meta_path)
        try:
            with open(meta_path) as fh:
                meta = json.load(fh)
            new_meta = migrated_meta(meta, keys)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise Refused(f"{meta_path}: cannot be migrated ({exc})") from None
        target = os.path.join(root, new_meta["run_name"])
        if target != folder and os.path.exists(target):
            raise Refused(f"{folder}: its name is now {new_meta['run_name']}, and {target} exists")
        moves.append((folder, target))
        if new_meta == meta and target == folder:
            continue
        print(f"[migrate] {os.path.relpath(folder, REPO)} -> {os.path.basename(target)} "
              f"(identity {new_meta['identity']['digest']})")
        if not dry_run:
            atomic_write_text(meta_path, json.dumps(new_meta, indent=1, default=float))
            if target != folder:
                os.rename(folder, target)
    return moves


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=prog("migrate"), description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", default=RUNS)
    ap.add_argument("--packings", default=PACKINGS)
    ap.add_argument("--dry-run", action="store_true", help="say what would change and change nothing")
    args = ap.parse_args(argv)
    try:
        keys = migrate_packings(args.packings, args.dry_run)
        migrate_runs(args.runs, keys, args.dry_run)
    except Refused as exc:
        print(f"[migrate] refused: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
