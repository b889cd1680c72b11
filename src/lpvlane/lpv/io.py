"""reduction.json: atomic write, validated read, and :func:`load_reduction`.

The file is plain JSON (schema ``lpvlane.reduction/1``); the loader rebuilds the
normalisation, the PCA basis, the polytope and a fresh :class:`Membership` from it, so later
stages never need the data set again.

The data file a reduction was made from is named by ``data_file`` *relative to the folder of
reduction.json* and pinned by ``data_sha256``; :func:`resolve_data_file` finds it there (never
relative to the current directory) and checks the hash.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from lpvlane.atomic import atomic_write_text, sha256_file
from lpvlane.errors import ConfigError
from lpvlane.lpv.membership import Membership, MembershipSettings
from lpvlane.lpv.normalization import Normalization
from lpvlane.lpv.pca import PCAReduction
from lpvlane.lpv.polytope import Box, Simplex
from lpvlane.lpv.reduction import SCHEMA, Reduction
from lpvlane.validation import check_array, check_choice, check_int, read_json, require_keys

_REQUIRED = ("schema", "theta_names", "l", "m", "normalization", "U_s", "singular_values",
             "eta_box", "theta_box", "polytope")
#: What a design needs of a reduction (the rest is checked when present).
DESIGN_REQUIRED = ("schema", "theta_names", "l", "m", "normalization", "U_s", "theta_box",
                   "polytope")


def write_json_atomic(path: str | Path, data: dict) -> Path:
    """Write ``data`` as JSON atomically (NaN rejected: reduction data must be finite)."""
    text = json.dumps(data, indent=1, allow_nan=False) + "\n"
    return atomic_write_text(path, text)


def write_reduction(path: str | Path, reduction: Reduction | dict) -> Path:
    """Write a reduction (or its summary dict) to ``path`` atomically.

    An existing ``data_file`` is rewritten relative to the folder of ``path`` and its SHA-256
    recorded as ``data_sha256``.
    """
    data = dict(reduction.summary if isinstance(reduction, Reduction) else reduction)
    src = data.get("data_file")
    if isinstance(src, str) and src and Path(src).is_file():
        target_dir = Path(path).resolve().parent
        data["data_file"] = Path(os.path.relpath(Path(src).resolve(), target_dir)).as_posix()
        data["data_sha256"] = sha256_file(src)
    return write_json_atomic(path, data)


def check_reduction_dict(data: dict, context: str,
                         required: tuple[str, ...] = _REQUIRED) -> dict:
    """Check keys, types, shapes and finiteness of a reduction.json mapping (ConfigError).

    ``required`` keys must be present; the other known keys are checked when present.
    """
    if data.get("schema") != SCHEMA:
        raise ConfigError(f"{context}: schema = {data.get('schema')!r:.60}; allowed: {SCHEMA!r} "
                          "(a file written by `lpvlane reduce`)")
    require_keys(data, required, context)
    try:
        l = check_int("l", data["l"], 1, 10, context=context)
        m = check_int("m", data["m"], 1, l, context=context)
        names = data["theta_names"]
        if not (isinstance(names, list) and len(names) == l
                and all(isinstance(n, str) for n in names)):
            raise ConfigError(f"{context}: theta_names = {names!r:.80}; allowed: a list of {l} "
                              "names")
        norm = data["normalization"]
        require_keys(norm, ("method", "offset", "scale"), f"{context}: normalization")
        check_choice("normalization.method", norm["method"], ("minmax", "zscore"),
                     context=context)
        check_array("normalization.offset", norm["offset"], (l,), context=context)
        scale = check_array("normalization.scale", norm["scale"], (l,), context=context)
        if np.any(scale <= 0):
            raise ConfigError(f"{context}: normalization.scale has entries <= 0; allowed: "
                              "positive numbers")
        check_array("U_s", data["U_s"], (l, m), context=context)
        if "U" in data:
            check_array("U", data["U"], (l, l), context=context)
        if "singular_values" in data:
            check_array("singular_values", data["singular_values"], (None,), context=context)
        if data.get("theta_mean") is not None:
            check_array("theta_mean", data["theta_mean"], (l,), context=context)
        for box, n in (("eta_box", m), ("theta_box", l)):
            if box not in data:
                continue
            require_keys(data[box], ("lower", "upper"), f"{context}: {box}")
            lo = check_array(f"{box}.lower", data[box]["lower"], (n,), context=context)
            hi = check_array(f"{box}.upper", data[box]["upper"], (n,), context=context)
            if np.any(hi < lo):
                raise ConfigError(f"{context}: {box}.upper < {box}.lower; allowed: upper >= lower")
        poly = data["polytope"]
        require_keys(poly, ("type", "vertices_eta"), f"{context}: polytope")
        check_choice("polytope.type", poly["type"], ("box", "tight-simplex", "corner-simplex"),
                     context=context)
        n_v = 2**m if poly["type"] == "box" else m + 1
        check_array("polytope.vertices_eta", poly["vertices_eta"], (n_v, m), context=context)
        if poly.get("vertices_theta") is not None:
            check_array("polytope.vertices_theta", poly["vertices_theta"], (n_v, l),
                        context=context)
    except ConfigError:
        raise
    except ValueError as exc:  # ParameterError from the check_* helpers
        raise ConfigError(str(exc)) from None
    src = data.get("data_file")
    if src is not None and not isinstance(src, str):
        raise ConfigError(f"{context}: data_file = {src!r:.60}; allowed: a path string or null")
    return data


def read_reduction_dict(path: str | Path, required: tuple[str, ...] = _REQUIRED) -> dict:
    """Read and check reduction.json (schema, required keys, shapes, finite numbers)."""
    p = Path(path)
    data = read_json(p, "reduction")
    return check_reduction_dict(data, str(p), required)


def resolve_data_file(reduction_path: str | Path, data: dict) -> Path | None:
    """The data file named in reduction.json, relative to its folder, hash-checked (or None).

    Raises
    ------
    ConfigError
        The named file is missing or its SHA-256 differs from ``data_sha256``.
    """
    src = data.get("data_file")
    if not src:
        return None
    p = Path(src)
    if not p.is_absolute():
        p = Path(reduction_path).parent / p
    if not p.is_file():
        raise ConfigError(f"{reduction_path}: data_file {src!r} not found at {p} (relative "
                          "paths are taken from the folder of the reduction file); pass the "
                          "data explicitly (--theta)")
    want = data.get("data_sha256")
    if want is not None and sha256_file(p) != want:
        raise ConfigError(f"{p}: content differs from the data_sha256 recorded in "
                          f"{reduction_path} (the data changed after the reduction); rerun "
                          "`lpvlane reduce` or pass the data explicitly (--theta)")
    return p


def reduction_from_dict(data: dict, membership: MembershipSettings | None = None) -> Reduction:
    """Rebuild a :class:`Reduction` from a reduction.json mapping."""
    norm = Normalization.from_dict(data["normalization"])
    l, m = int(data["l"]), int(data["m"])
    u_s = np.asarray(data["U_s"], float).reshape(l, m)
    if "U" in data:
        u = np.asarray(data["U"], float).reshape(l, l)
    else:
        # Older/minimal files: complete U_s to an orthonormal basis (only U_s is ever used).
        q = np.linalg.qr(np.hstack([u_s, np.eye(l)]))[0]
        u = np.hstack([u_s, q[:, m:l]])
    pca = PCAReduction(norm, u, np.asarray(data["singular_values"], float), m,
                       tuple(data["theta_names"]), int(data.get("n_samples", 0)))
    box = Box(np.asarray(data["eta_box"]["lower"]), np.asarray(data["eta_box"]["upper"]))
    pd = data["polytope"]
    verts = np.asarray(pd["vertices_eta"], float)
    if pd["type"] == "box":
        poly: Simplex | Box = Box(verts.min(axis=0), verts.max(axis=0))
    elif pd["type"] in ("tight-simplex", "corner-simplex"):
        poly = Simplex(verts, kind=pd["type"], info=pd.get("info", {}))
    else:
        raise ConfigError(f"unknown polytope type {pd['type']!r}")
    theta_box = (np.asarray(data["theta_box"]["lower"], float),
                 np.asarray(data["theta_box"]["upper"], float))
    return Reduction(pca, poly, Membership(poly, membership), box, theta_box, dict(data))


def load_reduction(path: str | Path, membership: MembershipSettings | None = None) -> Reduction:
    """Load reduction.json into a :class:`Reduction` (normalisation, U_s, polytope, membership)."""
    return reduction_from_dict(read_reduction_dict(path), membership)


def read_theta_npz(path: str | Path, n_theta: int | None = None
                   ) -> tuple[np.ndarray, np.ndarray | None, dict]:
    """(theta (N, l), t_s (N,) or None, meta) from a theta.npz; one-line ConfigError otherwise.

    Covers a missing file, a directory, a truncated or non-zip file, pickled (object) arrays,
    a missing ``theta`` array, wrong shapes, non-finite samples and an unreadable ``meta``.
    """
    p = Path(path)
    allowed = "a theta.npz written by `lpvlane collect`"
    try:
        z = np.load(p, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ConfigError(f"{p}: a single .npy array, not an .npz archive; allowed: "
                              f"{allowed}")
        with z:
            if "theta" not in z.files:
                raise ConfigError(f"{p}: no array 'theta' (found {z.files}); allowed: {allowed}")
            theta_raw = z["theta"]
            t_raw = z["t_s"] if "t_s" in z.files else None
            meta_raw = z["meta"] if "meta" in z.files else None
    except ConfigError:
        raise
    except FileNotFoundError:
        raise ConfigError(f"theta file not found: {p}") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory; allowed: {allowed}") from None
    except (EOFError, zipfile.BadZipFile, zipfile.LargeZipFile):
        raise ConfigError(f"{p}: truncated or not an .npz archive; allowed: {allowed}") from None
    except ValueError as exc:
        text = "pickled (object) data" if "pickle" in str(exc) else str(exc)
        raise ConfigError(f"{p}: cannot read ({text}); allowed: {allowed}") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror or exc}); allowed: {allowed}") from None
    ctx = str(p)
    if theta_raw.dtype.kind not in "fiu":
        raise ConfigError(f"{p}: theta has dtype {theta_raw.dtype}; allowed: numbers")
    theta = check_array("theta", theta_raw, (None, n_theta), context=ctx, min_rows=1)
    t_s = None
    if t_raw is not None:
        if t_raw.dtype.kind not in "fiu":
            raise ConfigError(f"{p}: t_s has dtype {t_raw.dtype}; allowed: numbers")
        t_s = check_array("t_s", t_raw, (theta.shape[0],), context=ctx)
    meta: dict = {}
    if meta_raw is not None:
        try:
            meta = json.loads(str(meta_raw[()]))
        except (ValueError, RecursionError):
            raise ConfigError(f"{p}: meta is not valid JSON; allowed: {allowed}") from None
        if not isinstance(meta, dict):
            raise ConfigError(f"{p}: meta is {type(meta).__name__}; allowed: a JSON object")
    return theta, t_s, meta
