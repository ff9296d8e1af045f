"""The model files in model/weights load and do their job on a scan they never saw."""
from pathlib import Path

import numpy as np
import pytest

from model.checkpoint import load_bundle
from model.clean import clean_points
from model.evaluation import point_metrics
from model.synth import ScannerParams, generate_scan

WEIGHTS = Path(__file__).resolve().parent.parent / "model" / "weights"


@pytest.mark.parametrize("name, rule", [("default.pt", "voted"), ("v14.pt", "voted"), ("v6.pt", "refined")])
def test_a_shipped_model_removes_most_ghosts_of_an_unseen_office_and_little_else(name, rule):
    bundle = load_bundle(WEIGHTS / name)
    assert bundle.pipeline.unprojection == rule and 0.3 <= bundle.pipeline.threshold <= 0.9
    scan = generate_scan("office", 7000, ScannerParams(step_deg=0.4), randomize_scanner=False)
    result = clean_points(scan.points, bundle)
    metrics = point_metrics(scan.labels.astype(bool), result.labels.astype(bool))
    assert metrics["recall"] >= 0.6 and metrics["precision"] >= 0.6
    assert np.mean(result.labels[scan.labels == 0]) <= 0.03


@pytest.mark.parametrize("use_intensity", [True, False])
def test_the_default_model_reads_the_scans_intensity_and_does_its_job_with_it_or_without(use_intensity):
    """With its intensity vote, and with its second head (vpr-cpu-v31's weights: an intensity head
    beside the geometry head), both heads reading the range with vpr-cpu-v37's 2 m floor."""
    bundle = load_bundle(WEIGHTS / "default.pt")
    assert bundle.vote_intensity is not None and bundle.refinement_intensity is not None
    assert bundle.refinement.min_range_m == bundle.refinement_intensity.min_range_m == 2.0
    scan = generate_scan("street", 7001, ScannerParams(step_deg=0.4), randomize_scanner=False)
    result = clean_points(scan.points, bundle, intensity=scan.intensity if use_intensity else None)
    assert result.intensity_used == use_intensity
    metrics = point_metrics(scan.labels.astype(bool), result.labels.astype(bool))
    assert metrics["recall"] >= 0.6 and metrics["precision"] >= 0.6
    assert np.mean(result.labels[scan.labels == 0]) <= 0.03


def test_the_default_model_removes_a_point_only_as_part_of_a_ghost_region():
    """Its region gate (vpr-cpu-v44: 30 square degrees, anywhere in the scan, tested on the points
    0.2 above the threshold): the office's ghosts go as before, and a scan without reflectors keeps
    the specks its scores flag."""
    bundle = load_bundle(WEIGHTS / "default.pt")
    gate = bundle.pipeline.region_gate
    assert gate is not None and gate.unit == "deg2" and gate.min_size == 30 and gate.near_steps is None
    assert gate.core_margin == pytest.approx(0.2)
    office = generate_scan("office", 7000, ScannerParams(step_deg=0.4), randomize_scanner=False)
    with_gate = clean_points(office.points, bundle, intensity=office.intensity)
    without = clean_points(office.points, bundle, intensity=office.intensity, region_gate=False)
    truth = office.labels.astype(bool)
    assert point_metrics(truth, with_gate.labels.astype(bool))["f1"] >= point_metrics(truth, without.labels.astype(bool))["f1"] - 0.01
    street = generate_scan("no_reflector", 7011, ScannerParams(step_deg=0.4), randomize_scanner=False)
    ungated = clean_points(street.points, bundle, intensity=street.intensity, region_gate=False)
    gated = clean_points(street.points, bundle, intensity=street.intensity)
    assert ungated.removed > 0 and gated.removed == 0 and gated.region_gate_kept == ungated.removed
