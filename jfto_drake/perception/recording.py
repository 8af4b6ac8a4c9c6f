"""The recording directory that ``jfto data record`` writes and ``jfto data extract`` reads.

Layout (frame index ``k`` zero-padded to 6 digits, camera ``c`` in ``left``/``right``)::

    recording.json            cameras (intrinsics, X_WC), baseline, labels, frame times, provenance
    <c>/color_<k>.png         8-bit RGB
    <c>/depth_<k>.png         16-bit depth in units of ``depth_scale_m`` (0 = no return)
    <c>/label_<k>.png         16-bit render labels (``labels`` in recording.json)
    hand_keypoints.npz        keypoints_C (T, 21, 3): HaMeR-style 3-D hand keypoints in the left camera frame
    object_model.ply          the object's model cloud in its frame O (what ICP tracks against)
    ground_truth.npz          t, X_WO (T,4,4), X_WH (4,4), X_OH, hand_keypoints_W (21,3): never read by extract

Optional inputs extract also accepts, instead of label images or depth:
    sam2/<c>/<obj_id>/<k:05d>.png   binary masks in the layout SAM2's video predictor is usually dumped
                                   (obj_id ``sam2_ids`` in recording.json: object 1, hand 2)
    pointmaps/<c>_<k>.npy          DUSt3R-style (H, W, 3) point maps in the LEFT camera frame at an unknown
                                   scale (``jfto data record --pointmaps``)
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jfto_drake.data.scenes import Camera
from jfto_drake.errors import DemoFormatError, RecordingError
from jfto_drake import fileio

FORMAT = "jfto-recording"
FORMAT_VERSION = 1
DEPTH_SCALE_M = 1e-4  # 0.1 mm per unit in the 16-bit depth PNGs (max 6.5 m)


def frame_name(kind: str, k: int) -> str:
    return f"{kind}_{k:06d}.png"


def write_png(path: Path, img: np.ndarray) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    if img.dtype == np.uint16:
        Image.fromarray(img).save(path)  # PIL writes I;16 PNGs
    else:
        Image.fromarray(img).save(path)


def read_png(path: Path) -> np.ndarray:
    from PIL import Image

    if not path.is_file():
        raise RecordingError(f"file {path}: missing")
    try:
        with Image.open(path) as im:
            a = np.array(im)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as err:  # UnidentifiedImageError is an OSError
        raise RecordingError(f"file {path}: not a readable PNG image ({err}); {_TODO}") from None
    return a


_TODO = "record it again with `jfto data record`"


_finite_number = fileio.finite_number


def _check_meta(meta: dict, f: Path) -> list[Camera]:
    """The cameras of recording.json ``meta`` after checking every field extraction reads."""
    cams = fileio.require(meta, "cameras", list, f, RecordingError, todo=_TODO)
    if not cams:
        raise fileio.fail(RecordingError, f, "is empty; a recording needs its cameras", field="cameras", todo=_TODO)
    out = []
    for i, c in enumerate(cams):
        field = f"cameras[{i}]"
        if not isinstance(c, dict):
            raise fileio.fail(RecordingError, f, f"must be an object, got {type(c).__name__}", field=field, todo=_TODO)
        for k in ("name", "X_WC", "width", "height", "fx", "fy", "cx", "cy"):
            if k not in c:
                raise fileio.fail(RecordingError, f, "missing (required)", field=f"{field}.{k}", todo=_TODO)
        if not isinstance(c["name"], str):
            raise fileio.fail(RecordingError, f, "must be a string", field=f"{field}.name", todo=_TODO)
        for k in ("width", "height"):
            if not (isinstance(c[k], int) and not isinstance(c[k], bool) and 0 < c[k] <= 100_000):
                raise fileio.fail(RecordingError, f, f"must be a positive pixel count, got {c[k]!r}", field=f"{field}.{k}",
                                  todo=_TODO)
        for k in ("fx", "fy", "cx", "cy"):
            if not _finite_number(c[k]):
                raise fileio.fail(RecordingError, f, f"must be a finite number, got {c[k]!r}", field=f"{field}.{k}",
                                  todo=_TODO)
        try:
            X = np.asarray(c["X_WC"], dtype=float)
        except (TypeError, ValueError, OverflowError):
            X = None
        if X is None or X.shape != (4, 4):
            raise fileio.fail(RecordingError, f, "must be a finite 4x4 pose (rows of numbers)", field=f"{field}.X_WC",
                              todo=_TODO)
        fileio.check_poses(X, f, RecordingError, f"{field}.X_WC", single=True, todo=_TODO)
        out.append(Camera.from_dict(c))
    t = fileio.require(meta, "t", list, f, RecordingError, todo=_TODO)
    if not t or not all(_finite_number(v) for v in t) or any(b <= a for a, b in zip(t, t[1:])):
        raise fileio.fail(RecordingError, f, "must be a non-empty, strictly increasing list of frame times in s",
                          field="t", todo=_TODO)
    d = fileio.require(meta, "depth_scale_m", (int, float), f, RecordingError, todo=_TODO)
    if not (_finite_number(d) and d > 0):
        raise fileio.fail(RecordingError, f, f"must be a positive number of metres, got {d!r}", field="depth_scale_m",
                          todo=_TODO)
    for k, types in (("baseline_m", (int, float)), ("task", str), ("demo", str), ("sam2_ids", dict)):
        if meta.get(k) is not None:
            fileio.require(meta, k, types, f, RecordingError, todo=_TODO)

    return out


@dataclass
class Recording:
    """A recording directory opened for reading."""

    root: Path
    meta: dict

    @staticmethod
    def open(root) -> "Recording":
        """Read and check ``root/recording.json``; RecordingError naming the file and field."""
        root = Path(root)
        f = root / "recording.json"
        if not f.is_file() and not f.is_symlink():
            raise RecordingError(f"file {f}: missing; is {root} a directory written by `jfto data record`?")
        meta = fileio.read_json(f, error=RecordingError, top=dict, todo=_TODO)
        if meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
            raise RecordingError(f"file {f}: format {meta.get('format')!r} version {meta.get('format_version')!r}; "
                                 f"this jfto_drake reads {FORMAT!r} version {FORMAT_VERSION}")
        rec = Recording(root, meta)
        rec._cameras = _check_meta(meta, f)
        return rec

    @property
    def cameras(self) -> list[Camera]:
        if getattr(self, "_cameras", None) is None:
            self._cameras = _check_meta(self.meta, self.root / "recording.json")
        return self._cameras

    @property
    def baseline_m(self) -> float:
        """The stereo baseline (m) that fixes the scale of point maps; RecordingError when absent."""
        f = self.root / "recording.json"
        b = fileio.require(self.meta, "baseline_m", (int, float), f, RecordingError,
                           todo="point maps need the stereo baseline in m; " + _TODO)
        if not (_finite_number(b) and b > 0):
            raise fileio.fail(RecordingError, f, f"must be a positive number of metres, got {b!r}", field="baseline_m",
                              todo=_TODO)
        return float(b)

    @property
    def n_frames(self) -> int:
        return len(self.meta["t"])

    @property
    def t(self) -> np.ndarray:
        return np.asarray(self.meta["t"], dtype=float)

    def depth(self, cam: str, k: int) -> np.ndarray:
        """(H, W) float depth in m, NaN where there is no return."""
        d = read_png(self.root / cam / frame_name("depth", k)).astype(np.float64) * float(self.meta["depth_scale_m"])
        d[d <= 0] = np.nan
        return d

    def label(self, cam: str, k: int) -> np.ndarray:
        return read_png(self.root / cam / frame_name("label", k)).astype(np.int32)

    def sam2_mask(self, cam: str, obj_id: int, k: int) -> np.ndarray | None:
        p = self.root / "sam2" / cam / str(obj_id) / f"{k:05d}.png"
        if not p.is_file():
            return None
        m = read_png(p)
        return (m[..., 0] if m.ndim == 3 else m) > 0

    def has_sam2(self) -> bool:
        return (self.root / "sam2").is_dir()

    def pointmap(self, cam: str, k: int) -> np.ndarray | None:
        p = self.root / "pointmaps" / f"{cam}_{k:06d}.npy"
        if not p.is_file() and not p.is_symlink():
            return None
        a = fileio.read_npy(p, error=RecordingError, kinds="f", todo=_TODO)
        if a.ndim != 3 or a.shape[2] != 3:
            raise fileio.fail(RecordingError, p, f"point map must be (H, W, 3), got {a.shape}", todo=_TODO)
        return a

    def has_pointmaps(self) -> bool:
        return (self.root / "pointmaps").is_dir()

    def hand_keypoints_C(self) -> np.ndarray | None:
        p = self.root / "hand_keypoints.npz"
        if not p.is_file() and not p.is_symlink():
            return None
        z = fileio.read_npz(p, error=RecordingError, required=("keypoints_C",), kinds="biufU", todo=_TODO)
        kp = z["keypoints_C"]
        if kp.ndim != 3 or kp.shape[1:] != (21, 3) or kp.dtype.kind not in "iuf":
            raise fileio.fail(RecordingError, p, f"must be (T, 21, 3) numbers, got {kp.shape} {kp.dtype}",
                              field="keypoints_C", todo=_TODO)
        if not np.all(np.isfinite(kp)):
            raise fileio.fail(RecordingError, p, f"holds {int(np.sum(~np.isfinite(kp)))} NaN/inf values",
                              field="keypoints_C", todo=_TODO)
        return np.array(kp, dtype=float)

    def object_model_O(self) -> np.ndarray:
        from jfto_drake.data.ply import read_ply

        p = self.root / "object_model.ply"
        if not p.is_file():
            raise RecordingError(f"file {p}: missing; extraction needs the object's model cloud in O")
        try:
            V, _ = read_ply(p)
        except DemoFormatError as err:
            raise RecordingError(f"{err}; {_TODO}") from None
        if not len(V) or not np.all(np.isfinite(V)):
            raise fileio.fail(RecordingError, p, "the object model must hold finite points", todo=_TODO)
        return V

    def ground_truth(self) -> dict:
        p = self.root / "ground_truth.npz"
        if not p.is_file() and not p.is_symlink():
            raise RecordingError(f"file {p}: missing (only recordings made by `jfto data record` have it)")
        z = fileio.read_npz(p, error=RecordingError, required=("X_WO",), todo=_TODO)
        # the poses the extraction is scored against: one per frame of recording.json, rigid, in m
        z["X_WO"] = fileio.check_poses(z["X_WO"], p, RecordingError, "X_WO", n=self.n_frames, todo=_TODO)
        for k in ("X_WH", "X_OH"):
            if k in z:
                z[k] = fileio.check_poses(z[k], p, RecordingError, k, single=True, todo=_TODO)
        if "t" in z and (z["t"].dtype.kind not in "iuf" or z["t"].shape != (self.n_frames,)
                         or not np.all(np.isfinite(z["t"]))):
            raise fileio.fail(RecordingError, p, f"must be {self.n_frames} finite frame times like recording.json's "
                              f"'t', got {z['t'].shape} {z['t'].dtype}", field="t", todo=_TODO)
        return z
