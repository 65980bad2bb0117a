"""Samples: future chains with stride and end clamping, keyframe and subtask targets, keyframes, view subsets,
padding across environments."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vkt_data.augment import AugmentConfig, ChainAugmentation
from vkt_data.samples import ChainSamples, SampleConfig, collate, forecast_steps, keyframes
from vkt_data.store import EpisodeStore, write_episode
from vkt_data.tokenizer import InstructionTokens


@pytest.fixture(scope="module")
def tokens():
    return InstructionTokens()


@pytest.fixture
def store(tmp_path, episodes):
    for i, episode in enumerate(episodes):
        write_episode(tmp_path, i, episode)
    return EpisodeStore(tmp_path)


def test_forecast_steps_stride_and_repeat_the_last_state():
    assert forecast_steps(3, 12, horizon=5, stride=2).tolist() == [3, 5, 7, 9, 11]
    assert forecast_steps(9, 12, horizon=5, stride=2).tolist() == [9, 11, 11, 11, 11]


def test_sample_carries_the_stored_chains_of_its_future_steps(store, episodes, tokens):
    samples = ChainSamples(store, SampleConfig(horizon=4, stride=3, image_size=32), tokens)
    assert len(samples) == sum(e.length for e in episodes)
    sample = samples[13]  # episode 1, step 1
    assert sample["images"].shape == (3, 3, 32, 32) and sample["chains"].shape == (3, 4, 20, 2)
    expected = episodes[1].chains[[1, 4, 7, 10]].transpose(1, 0, 2, 3)  # (V, T, N, 2) pixels of a 48 px image
    np.testing.assert_allclose(((sample["chains"] + 1) * 48 / 2 - 0.5).numpy(), expected, atol=1e-4)
    np.testing.assert_allclose(sample["actions"].numpy(), episodes[1].actions[[1, 2, 3, 4]])  # executed: stride 1
    assert sample["instruction"] == "reach to the right"  # the segment's instruction at step 1
    assert samples[20]["instruction"] == "move the arm to the left"  # outside the segment
    assert sample["text_tokens"][0] == 49406 and sample["task_id"] == samples.task_ids["grasp"]


def test_resized_intrinsics_still_project_onto_the_chain(store, tokens):
    """The scaled intrinsics and the stored extrinsics reproduce the normalised chain at the new size."""
    sample = ChainSamples(store, SampleConfig(horizon=1, image_size=32), tokens)[4]
    episode = store.episode(0)
    from vkt_chain import load_robot_spec

    spec = load_robot_spec("panda")
    points = spec.chain().points_3d(torch.from_numpy(episode.joint_positions[4]), n_points=20).float()
    K, E = sample["intrinsics"][0], sample["world_to_camera"][0]
    cam = points @ E[:3, :3].T + E[:3, 3]
    uv = cam @ K.T
    pixels = uv[:, :2] / uv[:, 2:]
    np.testing.assert_allclose(((pixels + 0.5) * 2 / 32 - 1).numpy(), sample["chains"][0, 0].numpy(), atol=1e-4)


def test_keyframes_are_gripper_changes_and_arrivals_at_rest():
    q = np.concatenate([np.linspace(0, 1, 5), np.ones(3), np.linspace(1, 2, 4)])[:, None]
    gripper = np.array([1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0])
    assert keyframes(q, gripper).tolist() == [0, 5, 6]  # start, comes to rest at 5, gripper closes at 6


def test_keyframe_start_only_samples_keyframes(store, tokens):
    samples = ChainSamples(store, SampleConfig(start="keyframes"), tokens)
    assert samples.index[:, 1].tolist().count(0) == 3  # step 0 of every episode
    assert set(samples.index[samples.index[:, 0] == 0, 1].tolist()) == {0, 6}  # gripper closes at step 6


def pixels(sample) -> np.ndarray:
    """A sample's chains back in pixels of the synthetic episodes' 48 px images: (V, T, N, 2)."""
    return ((sample["chains"] + 1) * 48 / 2 - 0.5).numpy()


def test_keyframe_targets_span_to_the_next_keyframe_between_recorded_steps(store, episodes, tokens):
    """Episode 0's keyframes are 0 and 6 (the gripper closes): from step 1, three chains at 1, 3.5 and 6, the middle
    one halfway between the stored chains of steps 3 and 4; from the last keyframe on, up to the episode's end."""
    samples = ChainSamples(store, SampleConfig(horizon=3, targets="keyframes", image_size=48), tokens)
    assert samples.target_steps(0, 1).tolist() == [1.0, 3.5, 6.0]
    assert samples.target_steps(0, 6).tolist() == [6.0, 8.5, 11.0]
    chains = episodes[0].chains.transpose(1, 0, 2, 3)  # (V, S, N, 2)
    got = pixels(samples[1])
    np.testing.assert_allclose(got[:, [0, 2]], chains[:, [1, 6]], atol=1e-4)
    np.testing.assert_allclose(got[:, 1], (chains[:, 3] + chains[:, 4]) / 2, atol=1e-4)
    np.testing.assert_allclose(samples[1]["actions"].numpy(), episodes[0].actions[[1, 2, 3]])  # executed: stride 1


def test_subtask_targets_span_to_the_end_of_the_steps_segment(store, tokens):
    """Steps 0-5 lie in the episode's one segment; the steps after it count as the episode's own subtask."""
    samples = ChainSamples(store, SampleConfig(horizon=4, targets="subtask"), tokens)
    assert samples.target_steps(0, 2).tolist() == [2.0, 3.0, 4.0, 5.0]
    assert samples.target_steps(0, 8).tolist() == [8.0, 9.0, 10.0, 11.0]
    assert samples.target_steps(0, 5).tolist() == [5.0] * 4  # the segment's last step


def test_chains_rendered_at_a_step_between_two_interpolate_the_joints(store, episodes, tokens):
    """The synthetic arm moves linearly in joint space, so the joints halfway between steps 3 and 4 are the arm's
    pose at 3.5: rendering them must give the chain that the projection of that pose gives."""
    from vkt_chain import Camera, load_robot_spec, render_chain

    episode = episodes[0]
    cameras = [Camera(K, E, 48, 48) for K, E in zip(episode.intrinsics[1], episode.world_to_camera[1], strict=True)]
    config = SampleConfig(horizon=3, targets="keyframes", image_size=48, chain="full", n_points=20)
    got = pixels(ChainSamples(store, config, tokens)[1])[:, 1]  # (V, N, 2) at step 3.5
    q = (episode.joint_positions[3] + episode.joint_positions[4]) / 2
    expected = render_chain(load_robot_spec("panda").chain(), torch.from_numpy(q[None]), cameras, n_points=20)
    np.testing.assert_allclose(got, expected.pixels[0].numpy(), atol=1e-3)


def test_unknown_targets_are_refused_by_name():
    with pytest.raises(ValueError, match=r"SampleConfig\.targets must be one of"):
        SampleConfig(targets="keyframe")


def test_view_subsets_keep_camera_order_and_are_drawn_afresh_at_every_visit(store, tokens):
    plain = ChainSamples(store, SampleConfig(horizon=2), tokens)[7]
    subsets = ChainSamples(store, SampleConfig(horizon=2, min_views=1), tokens, seed=3)
    torch.manual_seed(0)
    visits = [subsets[7] for _ in range(30)]
    assert {v["images"].shape[0] for v in visits} == {1, 2, 3}
    for visit in visits:  # every kept view is one of the sample's own, in camera order
        kept = [next(c for c in range(3) if torch.equal(plain["chains"][c], view)) for view in visit["chains"]]
        assert kept == sorted(kept) and len(set(kept)) == len(kept)
    torch.manual_seed(0)
    assert all(torch.equal(subsets[7]["images"], v["images"]) for v in visits[:1])  # reproducible from the seed


def test_collate_pads_views_tokens_and_actions_across_environments(tmp_path, tokens, make_episode):
    one_view = make_episode(seed=5, cameras=1, env="single")
    write_episode(tmp_path / "a", 0, make_episode(seed=4))
    write_episode(tmp_path / "b", 0, one_view)
    config = SampleConfig(horizon=3, image_size=32)
    a = ChainSamples(EpisodeStore(tmp_path / "a"), config, tokens, env_id=0)
    b = ChainSamples(EpisodeStore(tmp_path / "b"), config, tokens, env_id=1)
    short = dict(b[0], actions=b[0]["actions"][:, :5])  # an environment with a smaller action space
    batch = collate([a[0], short])
    assert batch.images.shape == (2, 3, 3, 32, 32)
    assert batch.view_mask.tolist() == [[True, True, True], [True, False, False]]
    assert batch.action_mask.sum(1).tolist() == [8, 5]
    assert not batch.chain_visible[1, 1:].any() and batch.env_id.tolist() == [0, 1]
    assert batch.text_mask.sum(1).tolist() == [len(a[0]["text_tokens"]), len(short["text_tokens"])]


def test_chains_rendered_again_match_the_stored_ones_and_the_end_effector_variant_is_the_fork(store, tokens):
    stored = ChainSamples(store, SampleConfig(horizon=3, image_size=32), tokens)[5]
    again = ChainSamples(store, SampleConfig(horizon=3, image_size=32, chain="full", n_points=20), tokens)[5]
    torch.testing.assert_close(again["chains"], stored["chains"], atol=1e-4, rtol=0)  # static cameras: identical
    ee = ChainSamples(store, SampleConfig(horizon=3, image_size=32, chain="end_effector", n_points=20), tokens)[5]
    spread = lambda c: (c.amax(-2) - c.amin(-2)).norm(dim=-1).mean()  # noqa: E731
    assert ee["chains"].shape == stored["chains"].shape and spread(ee["chains"]) < 0.5 * spread(stored["chains"])
    with pytest.raises(ValueError, match=r"SampleConfig\.chain must be one of"):
        SampleConfig(chain="wrist")


def test_augmentation_is_drawn_afresh_at_every_visit_and_reproducibly_from_the_seed(store, tokens):
    samples = ChainSamples(store, SampleConfig(horizon=2), tokens, augment=ChainAugmentation(AugmentConfig()), seed=1)
    torch.manual_seed(5)
    first, second = samples[4], samples[4]
    assert not torch.equal(first["chains"], second["chains"])  # another warp on the second visit
    torch.manual_seed(5)
    assert torch.equal(samples[4]["chains"], first["chains"]) and torch.equal(samples[4]["chains"], second["chains"])
