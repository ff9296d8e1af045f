"""Several head sets on one network (model/checkpoint.py, HeadSet): "refined" and "voted" score the
mean of the sets' scores, the cell rules are the network's alone, such a file says it needs a vpr
that reads it, one-set files keep the first format, sets must have the same heads, training refuses
a file with several, and scripts/add_head_set.py joins two files only where they share a network."""
from dataclasses import replace

import numpy as np
import pytest
import torch

from model import inference
from model.checkpoint import (FORMAT, FORMAT_HEAD_SETS, HeadSet, load_bundle, require_one_head_set,
                              save_bundle)
from model.errors import ScanInputError
from model.model_file import read_header
from model.prepare import prepare
from model.refinement import RefinementHead
from model.vote import VOTE_FEATURES, VoteHead
from tests.conftest import mirror_room
from tests.test_head_min_range import run_script
from tests.test_inference import plumbing_bundle


def with_vote(bundle, seed: int):
    torch.manual_seed(seed)
    bundle.vote = VoteHead(VOTE_FEATURES, 8).eval()
    return bundle


def other_heads(bundle, seed: int):
    """The bundle with heads of other (untrained, seeded) weights on the same network."""
    torch.manual_seed(seed)
    head = bundle.refinement
    refinement = RefinementHead(head.in_features, mirror=head.mirror, hidden=head.hidden).eval()
    return replace(bundle, refinement=refinement, vote=VoteHead(VOTE_FEATURES, 8).eval())


def joined(first, second):
    """first with second's heads as its second set, judging by "voted" (the shipped models' rule)."""
    return replace(first, pipeline=first.pipeline.model_copy(update={"unprojection": "voted"}),
                   more_heads=(HeadSet(refinement=second.refinement, vote=second.vote),))


def scored(bundle, rule):
    points, _ = mirror_room()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    prob, cell_feats = inference.predict_cells(bundle, prepared)
    return inference.score_points(bundle, prepared, prob, cell_feats, rule), (prepared, prob, cell_feats)


def test_two_sets_score_the_mean_of_each_set_alone_and_the_cell_rules_are_the_networks():
    first = with_vote(plumbing_bundle(), 1)
    second = other_heads(first, 2)
    both = joined(first, second)
    for rule in ("refined", "voted"):
        alone = [scored(bundle, rule)[0] for bundle in (first, second)]
        assert not np.allclose(*alone)                       # the sets judge differently
        mean, _ = scored(both, rule)
        assert mean.dtype == np.float32
        np.testing.assert_allclose(mean, (alone[0] + alone[1]) / 2, atol=1e-6)
    np.testing.assert_array_equal(scored(both, "eq5")[0], scored(first, "eq5")[0])
    _, (prepared, prob, cell_feats) = scored(both, "voted")
    by_rule = inference.scores_by_rule(both, prepared, prob, cell_feats, ["refined", "voted", "eq5", None])
    np.testing.assert_allclose(by_rule["refined"], scored(both, "refined")[0], atol=1e-6)
    np.testing.assert_allclose(by_rule["voted"], scored(both, "voted")[0], atol=1e-6)
    np.testing.assert_array_equal(by_rule["eq5"], scored(first, "eq5")[0])
    np.testing.assert_array_equal(by_rule[None], by_rule["voted"])      # None: the model's own rule


def test_a_file_with_two_sets_loads_with_both_and_needs_the_second_format_one_set_keeps_the_first(tmp_path):
    first = with_vote(plumbing_bundle(), 1)
    both = joined(first, other_heads(first, 2))
    one_path, two_path = tmp_path / "one.pt", tmp_path / "two.pt"
    save_bundle(first, one_path)
    save_bundle(both, two_path)
    assert torch.load(one_path, weights_only=True)["format"] == FORMAT
    assert torch.load(two_path, weights_only=True)["format"] == FORMAT_HEAD_SETS
    assert read_header(two_path).name == both.name
    loaded = load_bundle(two_path)
    assert len(loaded.more_heads) == 1 and load_bundle(one_path).more_heads == ()
    np.testing.assert_array_equal(scored(loaded, "voted")[0], scored(both, "voted")[0])


def test_a_file_of_an_unknown_format_is_refused_naming_the_formats_read(tmp_path):
    path = tmp_path / "future.pt"
    save_bundle(plumbing_bundle(), path)
    payload = torch.load(path, weights_only=True)
    payload["format"] = "vpr-model/9"
    torch.save(payload, path)
    with pytest.raises(ScanInputError, match=r"format 'vpr-model/9'.*vpr-model/1, vpr-model/2"):
        load_bundle(path)


def test_a_set_with_other_heads_than_the_models_own_is_refused():
    first = with_vote(plumbing_bundle(), 1)
    with pytest.raises(ValueError, match="head set 2 has the heads refinement, the model's own are refinement, vote"):
        replace(first, more_heads=(HeadSet(refinement=first.refinement),))


def test_a_saved_file_whose_sets_do_not_match_is_refused_by_name(tmp_path):
    first = with_vote(plumbing_bundle(), 1)
    path = tmp_path / "two.pt"
    save_bundle(joined(first, other_heads(first, 2)), path)
    payload = torch.load(path, weights_only=True)
    payload["more_heads"][0]["vote"] = None
    torch.save(payload, path)
    with pytest.raises(ScanInputError, match="two.pt: model 'untrained': head set 2"):
        load_bundle(path)


def test_training_refuses_a_file_with_several_sets(tmp_path):
    first = with_vote(plumbing_bundle(), 1)
    both = joined(first, other_heads(first, 2))
    assert require_one_head_set(first, "x") is first
    with pytest.raises(ScanInputError, match="holds 2 head sets; train_vote.py takes a model file with one"):
        require_one_head_set(both, "train_vote.py")
    path = tmp_path / "two.pt"
    save_bundle(both, path)
    refused = run_script("train_vote.py", path, "-o", tmp_path / "v.pt", "--name", "v", "--scans", path, "--val", path)
    assert refused.returncode != 0 and "holds 2 head sets" in refused.stderr


def test_add_head_set_joins_files_that_share_a_network_and_refuses_others(tmp_path):
    first = with_vote(plumbing_bundle(), 1)
    second = other_heads(first, 2)
    paths = {name: tmp_path / f"{name}.pt" for name in ("first", "second", "stranger", "joined")}
    save_bundle(first, paths["first"])
    save_bundle(replace(second, name="second", pipeline=second.pipeline.model_copy(update={"threshold": 0.7})),
                paths["second"])
    done = run_script("add_head_set.py", paths["first"], paths["second"], "-o", paths["joined"], "--name", "both")
    assert done.returncode == 0, done.stderr
    both = load_bundle(paths["joined"])
    assert both.name == "both" and both.pipeline.threshold == first.pipeline.threshold
    assert both.more_heads[0].metadata["from"]["model"] == "second"
    assert [entry["model"] for entry in both.metadata["head_sets_from"]] == ["untrained", "second"]
    np.testing.assert_allclose(scored(both, "voted")[0], (scored(first, "voted")[0] + scored(second, "voted")[0]) / 2,
                               atol=1e-6)
    torch.manual_seed(5)
    stranger = with_vote(plumbing_bundle(), 3)
    with torch.no_grad():
        next(stranger.network.parameters()).add_(0.01)
    save_bundle(stranger, paths["stranger"])
    refused = run_script("add_head_set.py", paths["first"], paths["stranger"], "-o", tmp_path / "x.pt", "--name", "x")
    assert refused.returncode != 0 and "the networks' weights differ" in refused.stderr
    again = run_script("add_head_set.py", paths["joined"], paths["joined"], "-o", tmp_path / "y.pt", "--name", "y")
    assert again.returncode != 0 and "holds 2 head sets; add one set at a time" in again.stderr


def test_cleaning_with_two_sets_removes_what_their_mean_puts_at_the_threshold():
    from model.clean import clean_points

    first = with_vote(plumbing_bundle(), 1)
    both = joined(first, other_heads(first, 2))
    points, _ = mirror_room()
    mean, _ = scored(both, "voted")
    threshold = float(np.quantile(mean, 0.9))        # the untrained heads' scores: some points above
    result = clean_points(points, both, threshold=threshold)
    np.testing.assert_allclose(result.scores, mean, atol=1e-6)
    assert result.labels.any() and not result.labels.all()
    np.testing.assert_array_equal(result.labels, (result.scores >= threshold).astype(np.uint8))
