"""The files a finished job offers: the cleaned scan (the input's format unless asked otherwise),
the virtual points alone, labels and scores in input order, the report, the preview."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from worker.preview import preview_png

EXTENSIONS = {"npy": ".npy", "ply": ".ply", "text": ".txt", "las": ".las", "laz": ".laz", "pcd": ".pcd",
              "e57": ".e57", "ptx": ".ptx", "pts": ".pts"}


class ArtifactWriter:
    def __init__(self, folder: Path, scan, result, scan_record, options: dict, bundle):
        self.folder, self.scan, self.result = folder, scan, result
        self.scan_record, self.options, self.bundle = scan_record, options, bundle
        folder.mkdir(parents=True, exist_ok=True)
        requested = options.get("output_format") or "same"
        self.format = scan.format if requested == "same" else requested
        stem = Path(scan_record.filename).stem or "scan"
        self.stem, self.extension = stem, EXTENSIONS.get(self.format, "")

    def write_all(self, read_seconds: float) -> dict[str, tuple[Path, str]]:
        """name -> (local path, download file name)."""
        from model.scan_io import one_read_for_writes, write_scan

        labels = self.result.labels
        files: dict[str, tuple[Path, str]] = {}
        mark = bool(self.options.get("mark"))
        cleaned = self.folder / f"cleaned{self.extension}"
        keep = np.ones(len(labels), bool) if mark else labels == 0
        with one_read_for_writes(self.scan):   # a text scan's file read once for both outputs
            write_scan(self.scan, keep, cleaned, output_format=self.format,
                       mark=labels if mark else None)
            files["cleaned"] = (cleaned, f"{self.stem}_clean{self.extension}")
            if labels.any():
                virtual = self.folder / f"virtual{self.extension}"
                write_scan(self.scan, labels == 1, virtual, output_format=self.format)
                files["virtual"] = (virtual, f"{self.stem}_virtual{self.extension}")
        for name, array in (("labels", labels.astype(np.uint8)), ("scores", self.result.scores.astype(np.float32))):
            path = self.folder / f"{name}.npy"
            np.save(path, array)
            files[name] = (path, f"{self.stem}_{name}.npy")
        preview = self.folder / "preview.png"
        preview.write_bytes(self._preview())
        files["preview"] = (preview, f"{self.stem}_preview.png")
        report = self.folder / "report.json"
        report.write_text(json.dumps(self.report(read_seconds, {}), indent=2))
        files["report"] = (report, f"{self.stem}_report.json")
        return files

    def _preview(self) -> bytes:
        """The first station, in its own sensor frame (the frame the method saw)."""
        from model.clean import station_points

        station = self.scan.station_list()[0]
        points, _ = station_points(self.scan, station, self.scan_record.origin or None)
        return preview_png(points, self.result.labels[station.index])

    def report(self, read_seconds: float, stage_seconds: dict) -> dict:
        result, n = self.result, len(self.result.labels)
        return {
            "scan_id": self.scan_record.id, "filename": self.scan_record.filename,
            "format": self.scan.format, "output_format": self.format, "marked": bool(self.options.get("mark")),
            "points_in": n, "points_removed": result.removed, "points_out": n - result.removed,
            "removed_share": result.removed / n if n else 0.0,
            "points_at_origin_kept": result.dropped_zero_range,
            "points_outside_band_kept": int(getattr(result, "outside_band", 0)),
            "points_kept_by_region_gate": int(getattr(result, "region_gate_kept", 0)),
            "threshold": result.threshold,
            "rule": self.bundle.pipeline.unprojection,
            "intensity_used": bool(getattr(result, "intensity_used", False)),
            "model": {"name": self.bundle.name, "sha256": self.bundle.sha256},
            "stations": getattr(result, "stations", []),
            "warnings": list(self.scan.info.get("warnings", [])),
            # The pipeline's own stages, and the job's wall time per service stage (download,
            # projecting ... upload): the two use some of the same names for different spans.
            "seconds": {"read": read_seconds, **result.seconds},
            "stage_seconds": dict(stage_seconds),
        }
