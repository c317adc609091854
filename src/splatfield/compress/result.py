"""What :func:`splatfield.compress.pipeline.compress` returns, and fidelity measured as ``compare`` does."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from ..camera import Camera
from ..orbit import orbit_cameras
from ..splats import Splats
from .search import Fidelity, Probe, mean_lpips, mean_psnr, render_all

FIDELITY_VIEWS, FIDELITY_WIDTH, FIDELITY_HEIGHT = 8, 640, 480  # `splatfield compare`'s defaults


@dataclass
class CompressResult:
    """An encoded scene.

    Attributes:
        data: the .sfz file's bytes.
        decoded: the scene the file decodes to (bit for bit).
        quality: the quality knob used.
        psnr, ssim, lpips: fidelity of ``decoded`` against the input on compare's default views (None when
            not measured).
        probes: the qualities the target search measured.
        record: the settings JSON stored in the file.
        stream_bytes: bytes per stream.
        seconds: wall time per stage.
    """

    data: bytes
    decoded: Splats
    quality: float
    input_count: int
    sh_degree: int
    psnr: float | None = None
    ssim: float | None = None
    lpips: float | None = None
    probes: list[Probe] = field(default_factory=list)
    record: dict[str, Any] = field(default_factory=dict)
    stream_bytes: dict[str, int] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def bytes_per_splat(self) -> float:
        return len(self.data) / max(self.input_count, 1)

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures (what `splatfield compress --json` prints)."""
        ply = ply_bytes(self.input_count, self.sh_degree)
        target, bound = self.record.get("target_psnr"), self.record.get("max_lpips")
        met = None if target is None or self.psnr is None else (
            self.psnr >= target and (bound is None or (self.lpips is not None and self.lpips <= bound)))
        return {
            "bytes": len(self.data), "splats": self.input_count, "kept_splats": len(self.decoded),
            "bytes_per_splat": self.bytes_per_splat, "ply_bytes": ply, "ratio_vs_ply": ply / max(len(self.data), 1),
            "quality": self.quality, "psnr": self.psnr, "ssim": self.ssim, "lpips": self.lpips,
            "target_psnr": target, "max_lpips": bound, "met_target": met,
            "streams": self.stream_bytes, "probes": [asdict(p) for p in self.probes], "seconds": self.seconds,
        }


def ply_bytes(count: int, sh_degree: int) -> int:
    """Size of the graphdeco PLY (with its zero normals) that `splatfield convert` writes for such a scene."""
    from ..io.ply import property_names

    names = property_names(sh_degree)
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {count}\n"
              + "".join(f"property float {n}\n" for n in names) + "end_header\n")
    return len(header) + 4 * len(names) * count


def fidelity_cameras(splats: Splats) -> list[Camera]:
    """compare's default views of a scene: 8 orbit views at 640x480 framed on it."""
    return orbit_cameras(splats, FIDELITY_VIEWS, FIDELITY_WIDTH, FIDELITY_HEIGHT)


def measure_fidelity(result: CompressResult, fid: Fidelity, images: list | None = None) -> None:
    """Fill ``result.psnr / ssim / lpips`` as compare does (renders of the decoded scene against ``fid``'s)."""
    from .. import metrics

    images = images if images is not None else render_all(result.decoded, fid.cameras)
    result.psnr = mean_psnr(images, fid.reference)
    result.ssim = sum(float(metrics.ssim(a, b)) for a, b in zip(images, fid.reference, strict=True)) / len(images)
    result.lpips = mean_lpips(images, fid.reference)
