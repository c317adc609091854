"""PlayCanvas SOG version 2 ("spatially ordered Gaussians"), as @playcanvas/splat-transform 3.7 writes it.

A SOG scene is ``meta.json`` plus lossless 8-bit RGBA WebP images, either as files side by side (the folder
form) or as the members of one uncompressed ZIP, the bundled ``.sog``. Every per-splat image is W x H with
``W = ceil(sqrt(N) / 4) * 4`` and ``H = ceil(N / W / 4) * 4``; texel ``i`` (row-major from the top left) holds
splat ``i`` of the splats sorted into Morton order (splat-transform's order: 10 bits per axis over the scene's
box, runs of more than 256 equal codes re-sorted over their own box), and texels past N are zero.

* ``means_l.webp`` / ``means_u.webp``: low / high byte (RGB = x, y, z) of a 16-bit code of
  ``n = sign(p) * ln(|p| + 1)`` within ``meta.means.mins .. maxs`` (the transformed scene box); decoded
  ``n = min + (max - min) * code / 65535``, ``p = sign(n) * (exp(|n|) - 1)``.
* ``quats.webp``: the unit quaternion (w, x, y, z), negated if its largest-magnitude component is negative;
  RGB = ``255 * (c * sqrt(2) / 2 + 0.5)`` of the other three components in order, alpha = 252 + the index of
  the largest, which is rebuilt as ``sqrt(1 - a^2 - b^2 - c^2)``.
* ``scales.webp``: RGB = indices into ``meta.scales.codebook`` (256 log-scales) of the three log-scales.
* ``sh0.webp``: RGB = indices into ``meta.sh0.codebook`` (256 values) of the DC coefficients; alpha =
  ``255 * sigmoid(opacity)``.
* ``shN_centroids.webp`` / ``shN_labels.webp`` (SH degree 1-3, ``meta.shN.bands``): a palette of
  ``meta.shN.count`` centroids of the splats' bands 1-3 coefficient vectors, centroid ``j`` in the texels
  ``j * C .. j * C + C - 1`` (C = 3, 8 or 15 coefficients; 64 centroids per row of ``64 * C`` texels), RGB =
  indices into ``meta.shN.codebook`` of the coefficient's red, green and blue values; per splat a 16-bit
  palette label, low byte in R and high byte in G.

The codebooks and palette are computed as splat-transform computes them (see ``_quantize``): a 256-entry
optimal 1-D quantiser over all values of the attribute, and Lloyd's k-means of ``palette_size(N)``
centroids (``min(64, 2^floor(log2(N / 1024))) * 1024``) for ``sh_iterations`` iterations from random
splats, its centroids' values then quantised by a third 256-entry codebook.

Where this writer differs from splat-transform 3.7 (readers are unaffected; the first three give more accurate
values): positions, quaternion components and opacity are rounded to the nearest code (splat-transform
truncates); equal SH vectors are merged before the k-means (no more distinct vectors than palette entries: each
its own centroid) and after the last iteration every splat is labelled with its nearest final centroid;
WebP's ``exact`` mode keeps the colour codes of texels whose alpha is 0 (libwebp's default drops them);
``shN.count`` is the number of centroids stored; codebooks are written as the shortest decimals that give the
same float32 (a smaller meta.json); ZIP members carry their sizes in the local headers (no data descriptors);
an empty scene gets 4 x 4 images (splat-transform cannot write one).

Reading: alpha 255 and 0 in ``sh0.webp`` decode to opacity exactly 1 and 0 (logits +inf and -inf);
splat-transform clamps them to 1 -/+ 1e-6. Only version 2 is read (version 1 files have no ``version``).
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np
import torch
from PIL import Image

from .._atomic import atomic_write, atomic_write_files
from ..errors import SplatFormatError
from ..geometry import from_smallest_three, smallest_three
from ..morton import morton_order
from ..sh import num_sh_coeffs
from ..splats import Splats
from . import _quantize
from ._writing import checked_for_writing, warn_extras_dropped

VERSION = 2
META = "meta.json"
ZIP_MAGIC = b"PK\x03\x04"
CODEBOOK_SIZE = _quantize.CODEBOOK_SIZE
PALETTE_ROW = 64  # centroids per row of shN_centroids.webp
MAX_TEXTURE_SIDE = 16383  # WebP's limit
_QUAT_TAG = 252
_SQRT2 = math.sqrt(2.0)
# libwebp's own lossless defaults (WebPEncodeLosslessRGBA), which splat-transform 3.7 uses: measured on its
# files, Pillow at these settings reproduces its WebP sizes to the byte, and quality 100 / method 6 is
# 5-10x slower for at most 1% smaller files here (often larger).
WEBP_QUALITY = 70
WEBP_METHOD = 4

_FILES = {
    "means": ["means_l.webp", "means_u.webp"],
    "scales": ["scales.webp"],
    "quats": ["quats.webp"],
    "sh0": ["sh0.webp"],
    "shN": ["shN_centroids.webp", "shN_labels.webp"],
}


def texture_size(n: int) -> tuple[int, int]:
    """(width, height) of the per-splat images for ``n`` splats, multiples of 4.

    splat-transform's sizes; an empty scene (which splat-transform cannot write) gets 4 x 4 images.
    """
    if n == 0:
        return 4, 4
    width = math.ceil(math.sqrt(n) / 4) * 4
    return width, math.ceil(n / width / 4) * 4


def log_transform(x: np.ndarray) -> np.ndarray:
    """sign(x) ln(|x| + 1): finer position steps near the origin, coarser far out."""
    return np.sign(x) * np.log1p(np.abs(x))


def inverse_log_transform(n: np.ndarray) -> np.ndarray:
    return np.sign(n) * np.expm1(np.abs(n))


# ---------------------------------------------------------------------------------------------- writing
def _texels(n: int, columns: list[np.ndarray], alpha: np.ndarray | int = 255) -> np.ndarray:
    """(H, W, 4) uint8 image of per-splat RGB ``columns`` (each (n,)) and alpha; texels past n stay zero."""
    width, height = texture_size(n)
    out = np.zeros((width * height, 4), np.uint8)
    for i, column in enumerate(columns):
        out[:n, i] = column
    out[:n, 3] = alpha
    return out.reshape(height, width, 4)


def _webp(image: np.ndarray, quality: int, method: int) -> bytes:
    buffer = io.BytesIO()
    # exact=True keeps the RGB of texels whose alpha is 0 (splats of opacity 0 still need their colour codes)
    Image.fromarray(image, "RGBA").save(buffer, "WEBP", lossless=True, exact=True, quality=quality, method=method)
    return buffer.getvalue()


def _round_code(x: np.ndarray, top: int) -> np.ndarray:
    return np.clip(np.floor(x + 0.5), 0, top).astype(np.uint16 if top > 255 else np.uint8)


def _float32_list(values: np.ndarray) -> list[float]:
    """Float32 values as the Python floats of their shortest float32 decimals (they print that short)."""
    return [float(str(v)) for v in np.asarray(values, np.float32)]


def _encode_means(means: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Means (N, 3) in texel order -> (low, high) byte columns (N, 3) each and the meta entry."""
    lo = log_transform(means.min(0)) if len(means) else np.zeros(3)
    hi = log_transform(means.max(0)) if len(means) else np.zeros(3)
    span = hi - lo
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(span > 0, (log_transform(means) - lo) / span, 0.0)
    code = _round_code(t * 65535.0, 65535)
    meta = {"mins": lo.tolist(), "maxs": hi.tolist(), "files": _FILES["means"]}
    return (code & 0xFF).astype(np.uint8), (code >> 8).astype(np.uint8), meta


def _encode_quats(quats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quaternions (N, 4) (w, x, y, z) -> RGB bytes (N, 3) and alpha tags (N,)."""
    largest, rest = smallest_three(quats)
    rgb = _round_code(255.0 * (rest * _SQRT2 * 0.5 + 0.5), 255)
    return rgb, (_QUAT_TAG + largest).astype(np.uint8)


def _encode_palette(
    sh_rest: np.ndarray,
    device: torch.device,
    palette_size: int,
    iterations: int,
    seed: int,
    progress: Callable[[int, int], None] | None,
) -> tuple[np.ndarray, np.ndarray, int, list[float]]:
    """SH bands 1-3 (N, C, 3) -> palette image (rows, 64 C, 4), labels (N,), centroid count, codebook."""
    n, coeffs = sh_rest.shape[:2]
    # channel-major vectors (all red coefficients, then green, then blue), splat-transform's f_rest order
    vectors = np.ascontiguousarray(sh_rest.transpose(0, 2, 1).reshape(n, 3 * coeffs), dtype=np.float32)
    if n == 0:
        centroids, labels = vectors, np.zeros(0, np.int64)
    else:
        found, assigned = _quantize.kmeans(
            torch.from_numpy(vectors).to(device), palette_size, iterations=iterations, seed=seed, progress=progress
        )
        centroids, labels = found.cpu().numpy(), assigned.cpu().numpy()
    count = len(centroids)
    codebook, codes = _quantize.quantize_1d(centroids)
    rows = max(1, math.ceil(count / PALETTE_ROW))  # one row at least: an image cannot be empty
    image = np.zeros((rows * PALETTE_ROW * coeffs, 4), np.uint8)
    # texel j * C + c of the palette holds coefficient c of centroid j: R, G, B = channels
    image[: count * coeffs, :3] = codes.reshape(count, 3, coeffs).transpose(0, 2, 1).reshape(-1, 3)
    image[: count * coeffs, 3] = 255
    return image.reshape(rows, PALETTE_ROW * coeffs, 4), labels, count, _float32_list(codebook)


def encode(
    splats: Splats,
    sh_iterations: int = 10,
    palette_size: int | None = None,
    seed: int = 0,
    webp_quality: int = WEBP_QUALITY,
    webp_method: int = WEBP_METHOD,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, bytes]:
    """The files of a SOG scene, by name, the images first and ``meta.json`` last.

    Args: as :func:`write`.
    """
    device = splats.device  # checked_for_writing's copy is on the CPU; the palette k-means runs here
    splats = checked_for_writing(splats)
    n = len(splats)
    width, height = texture_size(n)
    if max(width, height) > MAX_TEXTURE_SIDE:
        raise ValueError(f"{n} splats need {width}x{height} images, beyond WebP's {MAX_TEXTURE_SIDE} per side")
    if sh_iterations < 1:
        raise ValueError(f"sh_iterations must be at least 1, got {sh_iterations}")
    arrays = {k: v.astype(np.float64) for k, v in splats.numpy().items()}
    order = morton_order(arrays["means"])
    files: dict[str, np.ndarray] = {}

    low, high, means_meta = _encode_means(arrays["means"][order])
    files["means_l.webp"] = _texels(n, list(low.T))
    files["means_u.webp"] = _texels(n, list(high.T))
    rgb, tags = _encode_quats(arrays["quats"][order])
    files["quats.webp"] = _texels(n, list(rgb.T), tags)
    scales_codebook, scale_codes = _quantize.quantize_1d(arrays["log_scales"])
    files["scales.webp"] = _texels(n, list(scale_codes[order].T))
    dc_codebook, dc_codes = _quantize.quantize_1d(arrays["sh"][:, 0])
    with np.errstate(over="ignore"):
        opacity = 1.0 / (1.0 + np.exp(-arrays["opacity_logits"][order]))
    files["sh0.webp"] = _texels(n, list(dc_codes[order].T), _round_code(opacity * 255.0, 255))

    meta: dict[str, Any] = {
        "version": VERSION,
        "asset": {"generator": f"splatfield {_version()}"},
        "count": n,
        "means": means_meta,
        "scales": {"codebook": _float32_list(scales_codebook), "files": _FILES["scales"]},
        "quats": {"files": _FILES["quats"]},
        "sh0": {"codebook": _float32_list(dc_codebook), "files": _FILES["sh0"]},
    }
    degree = splats.sh_degree
    if degree > 0:
        k = palette_size if palette_size is not None else _quantize.palette_size(max(n, 1))
        if not 1 <= k <= 1 << 16:
            raise ValueError(f"palette_size must be in 1..65536 (16-bit labels), got {k}")
        palette, labels, count, codebook = _encode_palette(
            arrays["sh"][:, 1:], device, k, sh_iterations, seed, progress
        )
        labels = labels[order]
        files["shN_centroids.webp"] = palette
        files["shN_labels.webp"] = _texels(n, [labels & 0xFF, labels >> 8])
        meta["shN"] = {"count": count, "bands": degree, "codebook": codebook, "files": _FILES["shN"]}
    encoded = {name: _webp(image, webp_quality, webp_method) for name, image in files.items()}
    encoded[META] = json.dumps(meta, separators=(",", ":")).encode()
    return encoded


def _version() -> str:
    from .. import __version__

    return __version__


def _zip(files: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, data in files.items():
            # a fixed timestamp keeps equal scenes byte-identical
            archive.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), data)
    return buffer.getvalue()


def is_folder_target(path: str | os.PathLike) -> bool:
    """True when ``path`` names the folder form (its file name is ``meta.json``)."""
    return Path(path).name.lower() == META


def write(
    splats: Splats,
    path: str | os.PathLike,
    sh_iterations: int = 10,
    palette_size: int | None = None,
    seed: int = 0,
    webp_quality: int = WEBP_QUALITY,
    webp_method: int = WEBP_METHOD,
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """Write ``splats`` as SOG: a bundled ``.sog`` ZIP, or the folder form when ``path`` ends in ``meta.json``.

    The folder (of the bundle, or the folder form's) must exist, as for every writer and splat-transform. The
    bundle is written atomically (a temporary file renamed over ``path``). The folder form writes every image
    and ``meta.json`` to temporary files and only then renames them into place, ``meta.json`` last: an error
    before the renames leaves the folder as it was; a crash during the renames (milliseconds) can leave new
    images beside an older ``meta.json`` (write again to repair); a hard kill before them leaves only hidden
    ``.NAME.*.tmp`` files.

    Args:
        splats: the splats (validated; values taken as float32). The file's order is Morton order, not
            ``splats``' order. Per-splat extras are dropped, with a DataLossWarning.
        path: ``NAME.sog`` or ``FOLDER/meta.json``.
        sh_iterations: k-means iterations for the SH palette (splat-transform's ``-i``, default 10).
        palette_size: SH palette centroids (at most 65536); None chooses splat-transform's
            ``min(64, 2^floor(log2(N / 1024))) * 1024``.
        seed: seeds the palette k-means (splat-transform seeds it from ``Math.random``).
        webp_quality, webp_method: Pillow's lossless WebP effort settings (libwebp's defaults, as
            splat-transform uses them).
        progress: ``progress(done, total)`` after each k-means pass; the k-means runs on ``splats.device``
            (a GPU, when the splats are there).
    """
    folder = Path(path).parent
    if not folder.is_dir():  # before the encoding, which can take minutes
        raise FileNotFoundError(f"cannot write {path}: folder {folder} does not exist")
    files = encode(splats, sh_iterations, palette_size, seed, webp_quality, webp_method, progress)
    warn_extras_dropped(splats, path, "SOG")
    if is_folder_target(path):
        files[Path(path).name] = files.pop(META)
        atomic_write_files(folder, files)
    else:
        with atomic_write(path) as f:
            f.write(_zip(files))


# ---------------------------------------------------------------------------------------------- reading
class _Source:
    """The files of a SOG scene: members of a ZIP, or files beside meta.json."""

    def __init__(self, path: str | os.PathLike) -> None:
        path = Path(path)
        if path.is_dir():
            path = path / META
        self.label = str(path)
        self.archive: zipfile.ZipFile | None = None
        self.folder = path.parent
        self.meta_name = path.name
        with open(path, "rb") as f:
            bundled = f.read(4) == ZIP_MAGIC
        if bundled:
            try:
                self.archive = zipfile.ZipFile(path)
            except (zipfile.BadZipFile, OSError) as e:
                raise SplatFormatError(f"{path}: not a readable ZIP archive: {e}") from None
            self.meta_name = META

    def read(self, name: str) -> bytes:
        where = f"{self.label}: {name}"
        if self.archive is not None:
            try:
                return self.archive.read(name)
            except KeyError:
                raise SplatFormatError(f"{where}: no such member in the archive") from None
            except (zipfile.BadZipFile, OSError, EOFError, zipfile.LargeZipFile) as e:
                raise SplatFormatError(f"{where}: corrupt member: {e}") from None
        try:
            return (self.folder / name).read_bytes()
        except FileNotFoundError:
            raise SplatFormatError(f"{where}: file not found beside {self.meta_name}") from None

    def close(self) -> None:
        if self.archive is not None:
            self.archive.close()


def _field(meta: dict, dotted: str, where: str) -> Any:
    value: Any = meta
    for key in dotted.split("."):
        if not isinstance(value, dict) or key not in value:
            raise SplatFormatError(f"{where}: meta.json lacks {dotted!r}")
        value = value[key]
    return value


def _codebook(meta: dict, dotted: str, where: str) -> np.ndarray:
    """A 256-entry codebook as float32 values (held in float64), as splat-transform's Float32Array holds it."""
    return _numbers(meta, dotted, CODEBOOK_SIZE, where).astype(np.float32).astype(np.float64)


def _numbers(meta: dict, dotted: str, length: int, where: str) -> np.ndarray:
    value = _field(meta, dotted, where)
    ok = isinstance(value, list) and len(value) == length
    ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    array = np.array(value, np.float64) if ok else np.zeros(0)
    if not ok or not np.isfinite(array).all():
        raise SplatFormatError(f"{where}: meta.json {dotted!r} must be a list of {length} finite numbers")
    return array


def _file_names(meta: dict, key: str, count: int, where: str) -> list[str]:
    names = _field(meta, f"{key}.files", where)
    if not (isinstance(names, list) and len(names) == count and all(isinstance(v, str) for v in names)):
        raise SplatFormatError(f"{where}: meta.json '{key}.files' must list {count} file names")
    for name in names:
        parts = PurePosixPath(name.replace("\\", "/")).parts
        if not parts or name.startswith(("/", "\\")) or ".." in parts:
            raise SplatFormatError(f"{where}: meta.json '{key}.files' names {name!r}, outside the scene")
    return names


def _integer(meta: dict, dotted: str, lo: int, hi: int, where: str) -> int:
    value = _field(meta, dotted, where)
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        raise SplatFormatError(f"{where}: meta.json {dotted!r} must be an integer in {lo}..{hi}, got {value!r}")
    return value


def _image(source: _Source, name: str, texels: int, width: int | None = None) -> np.ndarray:
    """The first ``texels`` texels (row-major) of an 8-bit RGB(A) image, as (texels, 4) uint8.

    ``width``, when given, is the width the image must have.
    """
    where = f"{source.label}: {name}"
    data = source.read(name)
    try:
        with Image.open(io.BytesIO(data)) as image:
            if image.mode not in ("RGB", "RGBA"):
                raise SplatFormatError(f"{where}: image mode {image.mode}, expected 8-bit RGB or RGBA")
            w, h = image.size
            if width is not None and w != width:
                raise SplatFormatError(f"{where}: the image is {w} texels wide, expected {width}")
            if w * h < texels:
                raise SplatFormatError(f"{where}: the {w}x{h} image has fewer than {texels} texels")
            pixels = np.asarray(image.convert("RGBA"))
    except SplatFormatError:
        raise
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as e:
        raise SplatFormatError(f"{where}: not a readable image: {e}") from None
    return pixels.reshape(-1, 4)[:texels]


def _alpha_to_logit(alpha: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(alpha) - np.log1p(-alpha)


def _decode_quats(texels: np.ndarray, where: str) -> np.ndarray:
    """(N, 4) RGBA texels -> (N, 4) unit quaternions (w, x, y, z)."""
    tag = texels[:, 3].astype(np.int64) - _QUAT_TAG
    bad = np.flatnonzero((tag < 0) | (tag > 3))
    if len(bad):
        raise SplatFormatError(
            f"{where}: quats.webp alpha of splat {bad[0]} is {texels[bad[0], 3]}, not {_QUAT_TAG}..{_QUAT_TAG + 3}"
        )
    return from_smallest_three(tag, (texels[:, :3] / 255.0 * 2.0 - 1.0) / _SQRT2)


def _meta(source: _Source) -> tuple[dict, int, int]:
    """meta.json of a source, checked as far as the header goes: (meta, splat count, SH degree)."""
    where = source.label
    try:
        meta = json.loads(source.read(source.meta_name))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SplatFormatError(f"{where}: meta.json is not valid JSON: {e}") from None
    if not isinstance(meta, dict):
        raise SplatFormatError(f"{where}: meta.json holds a {type(meta).__name__}, not an object")
    if meta.get("version") != VERSION:
        found = meta.get("version", "none (version 1)")
        raise SplatFormatError(f"{where}: SOG version {found} is not supported (only version {VERSION})")
    n = _integer(meta, "count", 0, MAX_TEXTURE_SIDE**2, where)
    degree = _integer(meta, "shN.bands", 0, 3, where) if "shN" in meta else 0
    return meta, n, degree


def _opened(path: str | os.PathLike, use: Callable[[_Source], Any]) -> Any:
    source = _Source(path)
    try:
        return use(source)
    finally:
        source.close()


def read_header(path: str | os.PathLike) -> tuple[int, int, str]:
    """(splat count, SH degree, a description) from meta.json alone, without decoding any image.

    Raises:
        SplatFormatError: as :func:`read`, for the archive and meta.json.
    """
    def header(source: _Source) -> tuple[int, int, str]:
        meta, n, degree = _meta(source)
        form = "bundle" if source.archive is not None else "folder"
        palette = f", {_integer(meta, 'shN.count', 0, 1 << 16, source.label):,}-entry SH palette" if degree else ""
        return n, degree, f"SOG v{VERSION} {form}{palette}"

    return _opened(path, header)


def read(path: str | os.PathLike, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32) -> Splats:
    """Read a SOG scene (version 2): a ``.sog`` bundle, a ``meta.json`` file, or the folder holding one.

    Splats come in the file's (Morton) order.

    Args:
        path: the bundle, meta.json, or its folder.
        device, dtype: of the returned tensors.

    Raises:
        SplatFormatError: an unreadable ZIP or member, meta.json that is not JSON, not version 2 or lacks or
            mangles a field (named in the message), a missing or undecodable image, an image with fewer texels
            than splats, or texels out of range (a quaternion tag, a palette label).
    """
    return _opened(path, lambda source: _read(source, device, dtype))


def _read(source: _Source, device: str | torch.device, dtype: torch.dtype) -> Splats:
    where = source.label
    meta, n, degree = _meta(source)
    lo, hi = _numbers(meta, "means.mins", 3, where), _numbers(meta, "means.maxs", 3, where)
    low_name, high_name = _file_names(meta, "means", 2, where)
    low = _image(source, low_name, n)[:, :3].astype(np.int64)
    high = _image(source, high_name, n)[:, :3].astype(np.int64)
    span = np.where(hi - lo == 0, 1.0, hi - lo)
    means = inverse_log_transform(lo + span * ((low | (high << 8)) / 65535.0))

    quats = _decode_quats(_image(source, _file_names(meta, "quats", 1, where)[0], n), where)
    scales_codebook = _codebook(meta, "scales.codebook", where)
    log_scales = scales_codebook[_image(source, _file_names(meta, "scales", 1, where)[0], n)[:, :3]]
    dc_codebook = _codebook(meta, "sh0.codebook", where)
    sh0 = _image(source, _file_names(meta, "sh0", 1, where)[0], n)
    opacity_logits = _alpha_to_logit(sh0[:, 3] / 255.0)

    sh = np.zeros((n, num_sh_coeffs(degree), 3))
    sh[:, 0] = dc_codebook[sh0[:, :3]]
    if degree > 0:
        coeffs = num_sh_coeffs(degree) - 1
        count = _integer(meta, "shN.count", 0, 1 << 16, where)
        sh_codebook = _codebook(meta, "shN.codebook", where)
        centroids_name, labels_name = _file_names(meta, "shN", 2, where)
        # centroid j's coefficient c is texel j * C + c of rows 64 * C texels wide
        palette = _image(source, centroids_name, count * coeffs, PALETTE_ROW * coeffs)[:, :3]
        palette = palette.reshape(count, coeffs, 3)
        labels_texels = _image(source, labels_name, n)
        labels = labels_texels[:, 0].astype(np.int64) | (labels_texels[:, 1].astype(np.int64) << 8)
        bad = np.flatnonzero(labels >= count)
        if len(bad):
            raise SplatFormatError(
                f"{where}: {labels_name}: label {labels[bad[0]]} of splat {bad[0]} is beyond the "
                f"{count} palette entries"
            )
        sh[:, 1:] = sh_codebook[palette[labels]]
    return Splats.from_numpy(
        means=means, quats=quats, log_scales=log_scales, opacity_logits=opacity_logits, sh=sh,
        device=device, dtype=dtype,
    )


__all__ = ["encode", "inverse_log_transform", "log_transform", "read", "read_header", "texture_size",
           "write"]
