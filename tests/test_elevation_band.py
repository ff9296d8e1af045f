"""A model judges only the elevations it was trained on (model/elevation_band.py): the points
outside stay unjudged and out of its map, in `vpr clean`, `vpr evaluate` and the service alike."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bench.empty_room import bare_room
from model.checkpoint import load_bundle
from model.clean import clean_points
from model.config import PipelineConfig
from model.elevation_band import EDGE_MARGIN_DEG, elevations_deg, inside_band, scans_extent, union
from model.method_scores import method_scores
from model.synth import ScannerParams

WEIGHTS = Path(__file__).resolve().parent.parent / "model" / "weights"


def test_the_band_masks_only_what_lies_outside_and_none_means_everything():
    points = np.array([[1.0, 0, 0], [1.0, 0, 1.0], [1.0, 0, -1.0], [0.0, 0, 0]])   # 0, +45, -45 degrees, origin
    assert np.allclose(elevations_deg(points), [0, 45, -45, 0])
    assert inside_band(points, (-50.0, 50.0)) is None          # every point inside: no mask, no copy
    assert inside_band(points, None) is None and inside_band(points, (-90.0, 90.0)) is None
    assert inside_band(points, (-40.0, 60.0)).tolist() == [True, True, False, True]


def test_the_extent_of_training_scans_is_widened_by_the_margin_and_unions_keep_both():
    low, high = scans_extent([np.array([[1.0, 0, 0.5]]), np.array([[1.0, 0, -0.5], [0.0, 0, 0.0]])])
    edge = np.degrees(np.arctan(0.5))
    assert low == pytest.approx(-edge - EDGE_MARGIN_DEG) and high == pytest.approx(edge + EDGE_MARGIN_DEG)
    assert scans_extent([np.zeros((0, 3))]) is None
    # Within the snap of a pole, the band reaches it: the last rows below the zenith are full.
    assert scans_extent([np.array([[0.01, 0, 1.0], [1.0, 0, -1.0]])], pole_snap_deg=0.7) == pytest.approx(
        (-45.0 - EDGE_MARGIN_DEG, 90.0))
    assert union((-40.0, 60.0), (-60.0, 30.0)) == (-60.0, 60.0) and union(None, (-1.0, 1.0)) == (-1.0, 1.0)


def test_a_band_upside_down_or_past_the_poles_is_refused():
    with pytest.raises(ValueError, match="elevation_band_deg"):
        PipelineConfig(elevation_band_deg=(60.0, -40.0))
    with pytest.raises(ValueError, match="elevation_band_deg"):
        PipelineConfig(elevation_band_deg=(-95.0, 60.0))


def test_the_shipped_models_judge_the_field_of_view_of_their_training_scans():
    # v6 learned from vpr synth's fixed -40..+60 degrees; the default's last network stage from
    # scans of -72..-40 up to +60..+90 degrees as well (docs/MODEL_CARD.md, stage 8).
    scanner = ScannerParams()
    v6 = load_bundle(WEIGHTS / "v6.pt").pipeline.elevation_band_deg
    assert v6 == (scanner.elevation_min_deg - EDGE_MARGIN_DEG, scanner.elevation_max_deg + EDGE_MARGIN_DEG)
    low, high = load_bundle(WEIGHTS / "default.pt").pipeline.elevation_band_deg
    assert -72.5 < low < -71.5 and high == 90.0


def test_points_outside_the_band_are_kept_unjudged_and_the_rest_judged_as_alone():
    bundle = load_bundle(WEIGHTS / "default.pt")
    points = bare_room(60_000, low_deg=-85.0)   # below any training scan's field of view
    band = bundle.pipeline.elevation_band_deg
    inside = inside_band(points, band)
    assert 0 < (~inside).sum() < len(points)
    result = clean_points(points, bundle)
    alone = clean_points(points[inside], bundle)
    assert result.outside_band == int((~inside).sum())
    assert np.all(result.scores[~inside] == 0) and np.all(result.labels[~inside] == 0)
    assert np.array_equal(result.scores[inside], alone.scores)
    assert f"outside the elevations {band[0]:+.1f}..{band[1]:+.1f} degrees" in result.warnings[0]
    # `vpr evaluate`'s scores are `vpr clean`'s.
    scores = method_scores(points, np.zeros(len(points), np.uint8), ["model", "eq5"], bundle)
    assert np.array_equal(scores["model"], result.scores)
    assert np.all(scores["eq5"][~inside] == 0)


def test_a_model_without_a_recorded_band_judges_every_point():
    bundle = load_bundle(WEIGHTS / "default.pt")
    bundle = replace(bundle, pipeline=bundle.pipeline.model_copy(update={"elevation_band_deg": None}))
    result = clean_points(bare_room(20_000), bundle)
    assert result.outside_band == 0 and not result.warnings


@pytest.mark.parametrize("count", [200_000, 1_000_000])
def test_a_bare_corridor_scanned_over_a_wide_field_of_view_loses_almost_nothing(count):
    # vpr-cpu-v11, trained on -40..+60 degree scans only, removed 2.2 % and 5.5 % of these
    # corridors' walls as ghosts when it judged every elevation: the rows above +60 and below -40,
    # empty in all its training scans, were full (docs/RESULTS.md, "Scanners with a wider field of view").
    result = clean_points(bare_room(count), load_bundle(WEIGHTS / "default.pt"))
    assert result.removed / count <= 0.002


def test_a_field_of_view_is_widened_by_the_jitter_margin_within_the_poles():
    from model.elevation_band import EDGE_MARGIN_DEG, widened

    assert widened(-40.0, 60.0) == (-40.0 - EDGE_MARGIN_DEG, 60.0 + EDGE_MARGIN_DEG)
    assert widened(-89.9, 90.0) == (-90.0, 90.0)
