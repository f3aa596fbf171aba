"""The normaliser: positions with a margin, 6D rotations unscaled, gripper/progress on [0, 1]."""

import numpy as np
import pytest

from afford.data.normalize import MIN_POSITION_MARGIN, Normalizer
from afford.data.recipe import DataRecipe
from afford.frames import make_representation


def _actions(rng, n=50):
    from scipy.spatial.transform import Rotation

    pos = rng.uniform([0.1, -0.05, 0.0], [0.4, 0.05, 0.2], (n, 3))
    rot = Rotation.random(n, random_state=1).as_matrix()[:, :, :2].transpose(0, 2, 1).reshape(n, 6)
    return np.concatenate([pos, rot, rng.uniform(0.2, 0.6, (n, 1)), rng.uniform(0, 0.5, (n, 1))], axis=1)


def test_each_kind_is_scaled_its_own_way():
    rng = np.random.default_rng(0)
    a = _actions(rng)
    norm = Normalizer.fit(a, make_representation("oriented").action_fields, margin=0.2)
    y = norm.normalize(a)
    # positions: the demonstrated range lands inside [-1/1.4, 1/1.4], leaving room on both sides
    span = a[:, :3].max(0) - a[:, :3].min(0)
    pad = np.maximum(0.2 * span, MIN_POSITION_MARGIN)
    np.testing.assert_allclose(norm.low[:3], a[:, :3].min(0) - pad)
    assert np.all(np.abs(y[:, :3]) < 1 - 1e-3)
    np.testing.assert_allclose(y[:, 3:9], a[:, 3:9])  # 6D rotation entries unchanged
    np.testing.assert_allclose(y[:, 9:], 2 * a[:, 9:] - 1)  # [0, 1] -> [-1, 1], not the seen range
    np.testing.assert_allclose(norm.unnormalize(y), a, atol=1e-12)


def test_a_rotation_outside_the_training_range_survives_sampling_clip():
    """Clipping a sample to [-1, 1] (diffusers' clip_sample) keeps any rotation and a nearby
    position, which min-max on every dimension projected into the training range."""
    rng = np.random.default_rng(1)
    a = _actions(rng)
    a[:, 3:9] = np.tile([1, 0, 0, 0, 1, 0], (len(a), 1)) + rng.normal(0, 0.01, (len(a), 6))  # ~identity
    new = Normalizer.fit(a, make_representation("oriented").action_fields)
    old = Normalizer.fit(a)
    turned = a[0].copy()
    turned[3:9] = [0, 1, 0, -1, 0, 0]  # a quarter turn about z, never demonstrated
    turned[0] = a[:, 0].max() + 0.02  # 2 cm beyond the demonstrated range
    for norm, kept in ((new, True), (old, False)):
        back = norm.unnormalize(np.clip(norm.normalize(turned), -1, 1))
        assert np.allclose(back, turned, atol=1e-9) == kept


def test_round_trip_through_dict_and_layout_check():
    a = _actions(np.random.default_rng(2))
    fields = make_representation("oriented").action_fields
    norm = Normalizer.fit(a, fields, margin=0.3)
    back = Normalizer.from_dict(norm.to_dict())
    assert back.same_as(norm) and back.margin == 0.3
    back.check_layout(fields)
    with pytest.raises(ValueError, match="3: 'rot6d' \\(expected 'position'\\)"):
        back.check_layout(("position",) * 3 + ("position",) + fields[4:])
    with pytest.raises(ValueError, match="no 'kinds'.*older afford.*retrain"):
        Normalizer.from_dict({"low": [0.0] * 11, "high": [1.0] * 11})
    assert not Normalizer.fit(a, fields, margin=0.1).same_as(norm)


def test_plain_min_max_without_kinds_and_constant_dimensions():
    data = np.array([[0.0, 5.0], [2.0, 5.0]])
    norm = Normalizer.fit(data)
    np.testing.assert_allclose(norm.normalize(data), [[-1, 0], [1, 0]])
    np.testing.assert_allclose(norm.unnormalize(norm.normalize(data)), data)
    with pytest.raises(ValueError, match="NaN"):
        Normalizer.fit([[np.nan, 0.0]])
    with pytest.raises(ValueError, match="2 kinds for data of last dimension 3"):
        Normalizer.fit(np.zeros((2, 3)), ("position", "unit"))


def test_state_fields_follow_the_representation():
    assert make_representation("oriented").state_fields == \
        ("position",) * 3 + ("rot6d",) * 6 + ("unit",) + ("rot6d",) * 6 + ("range",) * 3
    assert make_representation("global").state_fields[-6:] == ("position",) * 3 + ("range",) * 3


def test_data_recipe_validates_and_names_differences():
    r = DataRecipe()
    assert r.noise_copies == 5 and DataRecipe.from_dict(r.to_dict()) == r
    assert r.differences(r.replace(noise_copies=0, subsample=2)) == ["noise_copies 5 != 0", "subsample 1 != 2"]
    with pytest.raises(ValueError, match="data noise_copies must be an integer >= 0"):
        DataRecipe(noise_copies=-1)
    with pytest.raises(ValueError, match="action_execute \\(16\\) does not fit"):
        DataRecipe(action_execute=16)
    with pytest.raises(ValueError, match="no fields \\['copies'\\]"):
        r.replace(copies=3)
    with pytest.raises(ValueError, match="data progress_input must be true or false, got 'yes'"):
        DataRecipe(progress_input="yes")
    with pytest.raises(ValueError, match="data progress_noise must be a number >= 0"):
        DataRecipe(progress_noise=-0.1)
