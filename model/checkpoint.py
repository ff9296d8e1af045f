"""Model files: the network, the optional refinement head and the pipeline settings they were
trained with, in one torch file. Loading never builds a model without trained weights."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import torch

from model.config import PipelineConfig
from model.errors import ModelNotInstalledError, ScanInputError
from model.file_hash import file_sha256
# DEFAULT_MODEL (the installed model) and the formats are read from here by callers.
from model.model_file import DEFAULT_MODEL, FORMAT, FORMAT_HEAD_SETS, FORMATS, header_of  # noqa: F401
from model.network import VirtualPointNet
from model.refinement import MIRROR_COLUMNS, RefinementHead
from model.unprojection import UNPROJECTION_RULES
from model.vote import INTENSITY_FEATURES, VOTE_FEATURES, VoteHead


HEAD_NAMES = ("refinement", "refinement_intensity", "vote", "vote_intensity")


@dataclass
class HeadSet:
    """A further set of point heads on a bundle's network. Each set judges the same map and cell
    features with its own refinement heads and votes, and the rules "refined" and "voted" average
    the sets' scores (model/inference.py): two head runs of one recipe err in different places
    (docs/RESULTS.md, "Two head sets in one model file"). A set has the same heads as
    the bundle's own, so every rule the bundle allows is averaged over all of them."""
    refinement: RefinementHead | None = None
    refinement_intensity: RefinementHead | None = None
    vote: VoteHead | None = None
    vote_intensity: VoteHead | None = None
    metadata: dict = field(default_factory=dict)   # where the set came from (scripts/add_head_set.py)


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
    # Head sets beyond the bundle's own, whose scores "refined" and "voted" average with its own.
    more_heads: tuple[HeadSet, ...] = ()

    def __post_init__(self):
        own = [getattr(self, name) is not None for name in HEAD_NAMES]
        for number, heads in enumerate(self.more_heads, start=2):
            theirs = [getattr(heads, name) is not None for name in HEAD_NAMES]
            if theirs != own:
                raise ValueError(f"model {self.name!r}: head set {number} has the heads "
                                 f"{_named(theirs)}, the model's own are {_named(own)}; a set must have the same")

    def eval(self) -> "ModelBundle":
        self.network.eval()
        for view in self.head_sets():
            for name in HEAD_NAMES:
                if getattr(view, name) is not None:
                    getattr(view, name).eval()
        return self

    def head_sets(self) -> list["ModelBundle"]:
        """This model once per head set, each holding one set's heads on the shared network and
        settings: itself first (its own heads), then one per HeadSet in `more_heads`."""
        return [self] + [replace(self, more_heads=(), **{name: getattr(heads, name) for name in HEAD_NAMES})
                         for heads in self.more_heads]

    def reads_intensity(self) -> bool:
        """Whether any head of this model reads a scan's intensity."""
        return any(view.vote_intensity is not None or view.refinement_intensity is not None
                   for view in self.head_sets())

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


def require_one_head_set(bundle: ModelBundle, action: str) -> ModelBundle:
    """The bundle, where it has one head set; training on a file with several would retrain the
    first set's heads (or the network all sets read) under the others, so that is refused."""
    if bundle.more_heads:
        raise ScanInputError(f"model {bundle.name!r} holds {1 + len(bundle.more_heads)} head sets; {action} "
                             "takes a model file with one (train each set on its own file, then join them "
                             "with scripts/add_head_set.py)")
    return bundle


def _named(present: list[bool]) -> str:
    return ", ".join(name for name, there in zip(HEAD_NAMES, present) if there) or "none"


def _heads_payload(heads) -> dict:
    """The four heads of a bundle or a HeadSet as a payload's entries."""
    return {
        "refinement": _refinement_payload(heads.refinement),
        # Absent from files before it existed (vpr-cpu-v11 has none).
        "refinement_intensity": _refinement_payload(heads.refinement_intensity),
        # Absent from files before vpr-cpu-v10, which load with no vote head.
        "vote": _vote_payload(heads.vote),
        # Absent from files before vpr-cpu-v11.
        "vote_intensity": _vote_payload(heads.vote_intensity),
    }


def save_bundle(bundle: ModelBundle, path: Path) -> str:
    """Writes the bundle atomically (a crash leaves no half file) and returns its sha256."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        # A file with one head set keeps the first format, which every vpr reads.
        "format": FORMAT_HEAD_SETS if bundle.more_heads else FORMAT,
        "name": bundle.name,
        "pipeline": bundle.pipeline.model_dump(),
        "network_config": bundle.network.config.model_dump(),
        "network": bundle.network.state_dict(),
        **_heads_payload(bundle),
        "metadata": bundle.metadata,
    }
    if bundle.more_heads:
        payload["more_heads"] = [{**_heads_payload(heads), "metadata": heads.metadata} for heads in bundle.more_heads]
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
    if not isinstance(payload, dict) or payload.get("format") not in FORMATS:
        found = payload.get("format") if isinstance(payload, dict) else None
        raise ScanInputError(f"{path} is not a model file this vpr reads (format {found!r}; "
                             f"it reads {', '.join(FORMATS)}); a newer format needs a newer vpr")
    header = header_of(payload)
    network = VirtualPointNet(header.network)
    network.load_state_dict(payload["network"])
    more_heads = tuple(HeadSet(**_heads(path, saved), metadata=saved.get("metadata", {}))
                       for saved in payload.get("more_heads", []))
    try:
        bundle = ModelBundle(name=header.name, pipeline=header.pipeline, network=network,
                             metadata=payload.get("metadata", {}), sha256=file_sha256(path),
                             more_heads=more_heads, **_heads(path, payload))
    except ValueError as error:   # head sets that do not match: a file vpr did not write
        raise ScanInputError(f"{path}: {error}") from error
    return bundle.eval()


def _heads(path: Path, saved: dict) -> dict:
    """The four heads of a payload (or of one of its more_heads entries), None where absent."""
    return {
        "refinement": _refinement_head(path, saved.get("refinement")),
        "refinement_intensity": _refinement_head(path, saved.get("refinement_intensity")),
        "vote": _vote_head(path, saved.get("vote"), VOTE_FEATURES, "vote head"),
        "vote_intensity": _vote_head(path, saved.get("vote_intensity"), VOTE_FEATURES + INTENSITY_FEATURES,
                                     "intensity vote"),
    }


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
