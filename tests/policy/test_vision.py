"""The image-based baseline's policy: its encoders, its training on camera frames, and a
checkpoint that refuses images of other cameras or sizes."""

import numpy as np
import pytest
import torch
from tests.policy.conftest import tiny_config

from afford.policy import Policy
from afford.policy.checkpoint import CheckpointError
from afford.policy.config import SchedulerConfig, VisionConfig, get_preset
from afford.policy.train import train_policy
from afford.policy.vision import ImageConditionedNet, SpatialSoftmax, shift_images

SIZE = (24, 32)
CAMERAS = ("front", "wrist")


@pytest.fixture(scope="module")
def rendered():
    """Front and wrist frames of four different tea-world starts."""
    from afford.sim import TeaWorld

    env = TeaWorld(layout="ind", image_size=SIZE)
    frames = {c: [] for c in CAMERAS}
    for seed in range(4):
        env.reset(seed=seed, tasks=("T1",))
        for cam in CAMERAS:
            frames[cam].append(env.render(cam)[cam])
    return {c: np.stack(v) for c, v in frames.items()}


def _image_config(**changes):
    return tiny_config(vision=VisionConfig(cameras=CAMERAS, image_size=SIZE, features=16, shift=0),
                       scheduler=SchedulerConfig(num_inference_steps=8, prediction_type="sample"), **changes)


def test_a_tiny_image_policy_overfits_rendered_frames_it_tells_apart_only_by_the_images(rendered, tmp_path):
    """Four windows with one and the same state, each with its own frames and its own chunk:
    only the images can say which chunk to give, and after training each is given back."""
    rng = np.random.default_rng(0)
    state = np.zeros((1, 2, 10), np.float32)
    state[..., 3], state[..., 7] = 1.0, 1.0  # an identity 6D rotation; gripper open
    s = np.linspace(0, 1, 16)[:, None]
    chunks = np.zeros((4, 16, 11), np.float32)
    for i in range(4):
        chunks[i, :, :3] = s * rng.uniform(-0.2, 0.2, 3)
        chunks[i, :, 3], chunks[i, :, 7] = 1.0, 1.0
        chunks[i, :, 10] = s[:, 0]
    reps = 4  # windows per frame pair: one batch sees them all
    obs, actions = np.repeat(state, 4 * reps, axis=0), np.repeat(chunks, reps, axis=0)
    index = np.repeat(np.arange(4), reps)[:, None].repeat(2, axis=1)
    # 400 steps: at 150 the predictions were still the chunks' mean
    train_policy(obs, actions, _image_config(epochs=400, batch_size=16, lr=3e-3, checkpoint_every=400),
                 tmp_path, representation="image", progress=False, cpu=True, frames=rendered, frame_index=index)
    policy = Policy.load(tmp_path, candidates=1)
    assert policy.cameras == CAMERAS and policy.image_size == SIZE
    errors = np.zeros((4, 4))
    for i in range(4):
        images = {c: np.stack([rendered[c][i]] * 2) for c in CAMERAS}
        got = policy.predict_chunk(state[0], images=images, seed=0)
        errors[i] = np.abs(got[None, :, :3] - chunks[:, :, :3]).mean(axis=(1, 2))
    assert np.all(errors.argmin(axis=1) == np.arange(4)), errors
    spread = np.abs(chunks[:, None, :, :3] - chunks[None, :, :, :3]).mean(axis=(2, 3))
    nearest_other = np.where(np.eye(4, dtype=bool), np.inf, spread).min(axis=1)
    assert np.all(errors.diagonal() < 0.5 * nearest_other), (errors, spread)


def test_a_checkpoint_refuses_images_of_other_cameras_or_sizes(rendered, tmp_path):
    obs = np.zeros((8, 2, 10), np.float32)
    obs[..., 3], obs[..., 7] = 1.0, 1.0
    actions = np.tile(np.linspace(0, 1, 16, dtype=np.float32)[None, :, None], (8, 1, 11))
    train_policy(obs, actions, _image_config(epochs=1), tmp_path, representation="image", progress=False,
                 cpu=True, frames=rendered, frame_index=np.zeros((8, 2), np.int64))
    policy = Policy.load(tmp_path)
    good = {c: np.stack([rendered[c][0]] * 2) for c in CAMERAS}
    assert policy.act(obs[0], images=good).shape == (8, 11)
    with pytest.raises(ValueError, match=r"lack \['wrist'\]"):
        policy.act(obs[0], images={"front": good["front"]})
    with pytest.raises(ValueError, match=r"must be uint8 \(2, 24, 32, 3\)"):
        policy.act(obs[0], images={c: v[:, :12] for c, v in good.items()})
    with pytest.raises(ValueError, match="needs images of cameras"):
        policy.act(obs[0])
    # A checkpoint edited to claim another camera set no longer matches its weights' condition.
    import json

    cfg_path = tmp_path / "checkpoint" / "config.json"
    cfg = json.loads(cfg_path.read_text())
    cfg["vision"]["cameras"] = ["front"]
    cfg_path.write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="network.cond_dim"):
        Policy.load(tmp_path)


def test_image_training_is_refused_without_frames_or_with_the_wrong_preset(rendered, tmp_path):
    obs = np.zeros((8, 2, 10), np.float32)
    obs[..., 3], obs[..., 7] = 1.0, 1.0
    actions = np.zeros((8, 16, 11), np.float32)
    with pytest.raises(ValueError, match="needs camera images"):
        train_policy(obs, actions, _image_config(), tmp_path / "a", representation="image", progress=False, cpu=True)
    with pytest.raises(ValueError, match="--preset image"):
        train_policy(obs, actions, tiny_config(), tmp_path / "b", representation="image", progress=False, cpu=True)
    with pytest.raises(ValueError, match="record at that size"):
        train_policy(obs, actions, _image_config(), tmp_path / "c", representation="image", progress=False,
                     cpu=True, frames={c: v[:, :20] for c, v in rendered.items()},
                     frame_index=np.zeros((8, 2), np.int64))


def test_spatial_softmax_finds_the_brightest_spot():
    x = torch.full((1, 1, 9, 9), -10.0)
    x[0, 0, 2, 6] = 10.0  # row 2 of 9, column 6 of 9
    softmax = SpatialSoftmax(1, 1)
    with torch.no_grad():
        softmax.maps.weight.fill_(1.0)
        softmax.maps.bias.zero_()
    keypoint = softmax(x)[0].detach()
    np.testing.assert_allclose(keypoint.numpy(), [6 / 4 - 1, 2 / 4 - 1], atol=1e-3)


def test_shifting_moves_every_camera_and_step_of_a_sample_by_one_offset():
    images = torch.from_numpy(np.random.default_rng(0).integers(0, 255, (3, 2, 2, 16, 20, 3), dtype=np.uint8))
    gen = torch.Generator().manual_seed(0)
    assert torch.equal(shift_images(images, 0, gen), images)
    out = shift_images(images, 2, gen)
    assert out.shape == images.shape and out.dtype == torch.uint8
    for b in range(3):  # the interior of each sample is the original moved by its one (dy, dx)
        found = [(dy, dx) for dy in range(-2, 3) for dx in range(-2, 3)
                 if torch.equal(out[b, ..., 2:-2, 2:-2, :], images[b, ..., 2 + dy:14 + dy, 2 + dx:18 + dx, :])]
        assert len(found) == 1


def test_the_presets_encoders_take_their_image_size():
    for name in ("image", "image_resnet"):
        config = get_preset(name)
        net = ImageConditionedNet(config.network(11, 2 * 10 + 2 * 2 * config.vision.features), config.vision)
        h, w = config.vision.image_size
        images = torch.zeros((2, 2, 2, h, w, 3), dtype=torch.uint8)
        cond = net.condition(torch.zeros(2, 20), images)
        assert cond.shape == (2, 20 + 2 * 2 * config.vision.features)
        assert net(torch.zeros(2, 16, 11), torch.zeros(2, dtype=torch.long), cond).shape == (2, 16, 11)


@pytest.mark.parametrize("changes, message", [
    ({"cameras": ()}, "one or more distinct cameras"), ({"cameras": ("front", "front")}, "distinct cameras"),
    ({"backbone": "vit"}, "backbone must be one of"), ({"image_size": (8, 64)}, "each >= 16 pixels"),
    ({"features": 0}, "features must be an integer >= 1"), ({"shift": -1}, "shift must be an integer >= 0")])
def test_a_vision_config_names_what_is_wrong(changes, message):
    with pytest.raises(ValueError, match=message):
        VisionConfig(**changes)
    with pytest.raises(ValueError, match="unknown fields"):
        VisionConfig.from_dict({"cameras": ["front"], "colour": True})
