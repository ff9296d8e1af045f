"""Model files: the network, the optional refinement head and the pipeline settings they were
trained with, in one torch file. Loading never builds a model without trained weights."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import torch

from model.config import PipelineConfig
from model.errors import ModelNotInstalledError, ScanInputError
from model.file_hash import file_sha256
from model.model_file import DEFAULT_MODEL, FORMAT, header_of  # noqa: F401  (DEFAULT_MODEL: the installed model)
from model.network import VirtualPointNet
from model.refinement import MIRROR_COLUMNS, RefinementHead
from model.unprojection import UNPROJECTION_RULES
from model.vote import INTENSITY_FEATURES, VOTE_FEATURES, VoteHead


@dataclass
class ModelBundle:
    name: str
    pipeline: PipelineConfig
    network: VirtualPointNet
    refinement: RefinementHead | None = None
    metadata: dict = field(default_factory=dict)
    sha256: str = ""
    vote: VoteHead | None = None        # the neighbourhood vote (model/vote.py) of the rule "voted"
    # The vote for scans with intensity: the same inputs and the intensity's (model/vote.py,
    # IntensityTables); "voted" takes it where the scan's intensity is usable, else `vote`.
    vote_intensity: VoteHead | None = None
    # A refinement head for scans with intensity (it reads model.vote.IntensityTables.head_columns
    # too); where present, the intensity vote re-judges its scores.
    refinement_intensity: RefinementHead | None = None

    def eval(self) -> "ModelBundle":
        self.network.eval()
        for head in (self.refinement, self.vote, self.vote_intensity, self.refinement_intensity):
            if head is not None:
                head.eval()
        return self

    def reads_intensity(self) -> bool:
        """Whether any head of this model reads a scan's intensity."""
        return self.vote_intensity is not None or self.refinement_intensity is not None

    # What model.clean reads before the network runs, which a model still loading
    # (model.bundle_loader.BackgroundBundle) gives from its file's settings: the map's, the
    # normals', the paths' and the elevation band's settings, and the network's path levels.
    @property
    def preparation(self) -> PipelineConfig:
        return self.pipeline

    @property
    def path_levels(self) -> list[int]:
        return self.network.config.path_levels

    def ready(self) -> "ModelBundle":
        """The loaded model: itself (a BackgroundBundle waits for its load)."""
        return self

    def available_rules(self) -> tuple[str, ...]:
        """The unprojection rules this file's heads allow: the cell rules always, "refined" with a
        refinement head, "voted" with a vote head too."""
        needs = {"refined": (self.refinement,), "voted": (self.refinement, self.vote)}
        return tuple(rule for rule in UNPROJECTION_RULES
                     if all(head is not None for head in needs.get(rule, ())))

    def calibrated_threshold(self, rule: str) -> float | None:
        """The threshold validation chose for `rule`: the model's own for its own rule, else the one
        `scripts/select_default_rule.py` recorded per rule; None when the file records none."""
        if rule == self.pipeline.unprojection:
            return self.pipeline.threshold
        chosen = self.metadata.get("selection", {}).get("validation_best", {}).get(rule)
        return None if chosen is None else float(chosen["threshold"])

    def with_rule(self, rule: str, threshold: float | None = None) -> "ModelBundle":
        """The same weights unprojecting with `rule` (Eq. 5 is about 0.3 s per million points faster
        than the refinement head, at lower F1: docs/RESULTS.md), at `threshold` or else at the one
        calibrated for that rule. A threshold tuned for one rule is wrong for another, so a rule
        without a recorded calibration needs an explicit threshold."""
        if rule not in UNPROJECTION_RULES:
            raise ScanInputError(f"unknown unprojection rule {rule!r}; choose one of {', '.join(UNPROJECTION_RULES)}")
        if rule == "refined" and self.refinement is None:
            raise ScanInputError(f"model {self.name!r} has no refinement head; choose the rule eq5 or nearest_sampled")
        if rule == "voted" and (self.vote is None or self.refinement is None):
            raise ScanInputError(f"model {self.name!r} has no vote head; choose another rule than voted")
        threshold = self.calibrated_threshold(rule) if threshold is None else threshold
        if threshold is None:
            raise ScanInputError(f"model {self.name!r} records no threshold calibrated for the rule {rule!r}; "
                                 "give a threshold with it")
        return replace(self, pipeline=self.pipeline.model_copy(update={"unprojection": rule, "threshold": threshold}))


def save_bundle(bundle: ModelBundle, path: Path) -> str:
    """Writes the bundle atomically (a crash leaves no half file) and returns its sha256."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": FORMAT,
        "name": bundle.name,
        "pipeline": bundle.pipeline.model_dump(),
        "network_config": bundle.network.config.model_dump(),
        "network": bundle.network.state_dict(),
        "refinement": _refinement_payload(bundle.refinement),
        # Absent from files before it existed (vpr-cpu-v11 has none).
        "refinement_intensity": _refinement_payload(bundle.refinement_intensity),
        # Absent from files before vpr-cpu-v10, which load with no vote head.
        "vote": _vote_payload(bundle.vote),
        # Absent from files before vpr-cpu-v11.
        "vote_intensity": _vote_payload(bundle.vote_intensity),
        "metadata": bundle.metadata,
    }
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return file_sha256(path)



def load_bundle(path: Path | None = None) -> ModelBundle:
    """Loads `path`, or the installed default model; says clearly when there is none."""
    if path is None:
        if not DEFAULT_MODEL.exists():
            raise ModelNotInstalledError(
                "no model is installed: pass --model PATH to a trained model file "
                "(train one with `vpr train`); vpr never runs with untrained weights")
        path = DEFAULT_MODEL
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # a torch file that is not ours, or not a torch file at all
        raise ScanInputError(f"{path} is not a readable vpr model file ({type(error).__name__})") from error
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ScanInputError(f"{path} is not a vpr model file (expected format {FORMAT})")
    header = header_of(payload)
    network = VirtualPointNet(header.network)
    network.load_state_dict(payload["network"])
    refinement = _refinement_head(path, payload["refinement"])
    refinement_intensity = _refinement_head(path, payload.get("refinement_intensity"))
    vote = _vote_head(path, payload.get("vote"), VOTE_FEATURES, "vote head")
    vote_intensity = _vote_head(path, payload.get("vote_intensity"), VOTE_FEATURES + INTENSITY_FEATURES,
                                "intensity vote")
    return ModelBundle(name=header.name, pipeline=header.pipeline,
                       network=network, refinement=refinement, metadata=payload.get("metadata", {}),
                       sha256=file_sha256(path), vote=vote, vote_intensity=vote_intensity,
                       refinement_intensity=refinement_intensity).eval()


def _refinement_payload(head: RefinementHead | None) -> dict | None:
    return None if head is None else {
        "in_features": head.in_features, "mirror": head.mirror, "hidden": head.hidden,
        "activation": head.activation, "intensity": head.intensity, "min_range_m": head.min_range_m,
        "state": head.state_dict()}


def _refinement_head(path: Path, saved: dict | None) -> RefinementHead | None:
    if saved is None:
        return None
    mirror = int(saved.get("mirror", 0))
    if mirror and mirror not in MIRROR_COLUMNS:
        raise ScanInputError(f"{path}: its refinement head reads mirror features of version {mirror}, which "
                             f"this vpr does not know (it knows {sorted(MIRROR_COLUMNS)}); update vpr")
    head = RefinementHead(saved["in_features"], mirror=mirror,
                          hidden=saved.get("hidden", 48),   # 48 before it was kept
                          activation=saved.get("activation", "gelu"), intensity=saved.get("intensity", False),
                          min_range_m=saved.get("min_range_m", 0.0))   # 0 before it was kept
    head.load_state_dict(saved["state"])
    return head


def _vote_payload(head: VoteHead | None) -> dict | None:
    return None if head is None else {"in_features": head.in_features, "hidden": head.hidden,
                                      "state": head.state_dict()}


def _vote_head(path: Path, saved: dict | None, features: int, what: str) -> VoteHead | None:
    if saved is None:
        return None
    if saved["in_features"] != features:
        raise ScanInputError(f"{path}: its {what} reads {saved['in_features']} features, this vpr "
                             f"computes {features}; update vpr")
    head = VoteHead(saved["in_features"], saved["hidden"])
    head.load_state_dict(saved["state"])
    return head
