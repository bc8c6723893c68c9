"""The rollout collector (distnav/train/rollout.py) on scripted envs whose episodes end at known steps:
the LSTM state restarts with each episode, a truncated episode bootstraps from the state it stopped in
(before the reset), and the decoder's previous-frame target is masked on every episode's first step."""

from __future__ import annotations

import numpy as np
import torch

from distnav.model import ModelConfig, RegionModels, images_to_tensor, previous_frame_target
from distnav.train.rollout import EnvBatch

RES = 8
STOPPED = 250
"""Brightness of the frame an episode stops in: no other frame looks like it."""


class ScriptedEnv:
    """An env whose episodes end after ``lengths[k]`` steps, each end marked 'terminated' or 'truncated'.
    Frame brightness is the step number within the episode (STOPPED for the frame an episode ends in)."""

    def __init__(self, endings: list[tuple[int, str]]):
        self.endings, self.episode, self.t = list(endings), 0, 0

    def _obs(self, brightness: int) -> dict:
        return {"image": np.full((RES, RES, 3), brightness, np.uint8), "goal": np.zeros(3, np.float32),
                "last_action": np.zeros(3, np.float32)}

    def reset(self, seed=None, options=None):
        self.t = 0
        return self._obs(0), {}

    def step(self, action):
        self.t += 1
        length, how = self.endings[self.episode] if self.episode < len(self.endings) else (10**9, "")
        ended = self.t == length
        if ended:
            self.episode += 1
        obs = self._obs(STOPPED if ended else self.t)
        info = {"is_success": how == "terminated", "collisions": 0}
        return obs, 1.0, ended and how == "terminated", ended and how == "truncated", info

    def close(self):
        pass


def collect(endings_per_env, steps=5):
    torch.manual_seed(0)
    model = RegionModels(ModelConfig(resolution=RES, embedding_dim=8, hidden_dim=8, decoder_resolution=4), ["r"])
    head = model.head("r")
    lstm_inputs, values = [], []
    head.lstm.register_forward_hook(
        lambda m, args, out: lstm_inputs.append((args[1][0].clone(), args[0].shape[0], out[0].detach().clone())))
    head.critic.register_forward_hook(lambda m, args, out: values.append(out.detach().squeeze(1).clone()))
    images_seen = []
    model.encoder.register_forward_pre_hook(lambda m, args: images_seen.append(args[0][:, 0, 0, 0].clone()))
    envs = [ScriptedEnv(e) for e in endings_per_env]
    batch = EnvBatch(envs, seed=0, model=model)
    ended = []
    rollout = batch.collect(model, "r", steps, torch.Generator().manual_seed(0),
                            lambda length, ret, info: ended.append(length), aux=True)
    return rollout, lstm_inputs, values, images_seen, ended


def test_the_lstm_state_restarts_at_every_episodes_first_step():
    # env 0 terminates after 2 steps (its second episode starts at step 2); env 1 runs on.
    rollout, lstm_inputs, _, _, ended = collect([[(2, "terminated")], []])
    batched = [h for h, batch, _ in lstm_inputs if batch == 2]
    acting = batched[:5]  # one acting call per step; the last one values the state after the rollout
    assert len(batched) == 6 and ended == [2]
    assert torch.count_nonzero(acting[0]) == 0  # the very first step: zero state for both
    assert torch.count_nonzero(acting[1][0]) > 0 and torch.count_nonzero(acting[2][0]) == 0  # env 0 restarted
    assert all(torch.count_nonzero(h[1]) > 0 for h in acting[1:])  # env 1 carried its state on
    assert rollout.terminated[:, 0].tolist() == [False, True, False, False, False]


def test_a_truncated_episode_bootstraps_from_the_state_it_stopped_in():
    rollout, lstm_inputs, values, images, _ = collect([[(3, "truncated")], [(2, "terminated")]])
    # After step 3's acting call, one extra call values env 0's stopped frame, before it is reset.
    bootstraps = [k for k, (_, batch, _) in enumerate(lstm_inputs) if batch == 1]
    assert len(bootstraps) == 1
    k = bootstraps[0]
    assert [round(255 * v) for v in images[k].tolist()] == [STOPPED]  # the frame it stopped in, not the reset one
    assert torch.equal(lstm_inputs[k][0][0], lstm_inputs[k - 1][2][0])  # from the state after that step ...
    assert rollout.truncated_values[2, 0] == values[k][0] != 0  # ... and the value the critic gave it
    assert rollout.ended[2, 0] and not rollout.terminated[2, 0]
    # No bootstrap value anywhere else: not for the terminated episode, not for running ones.
    mask = torch.ones_like(rollout.truncated_values, dtype=torch.bool)
    mask[2, 0] = False
    assert torch.count_nonzero(rollout.truncated_values[mask]) == 0


def test_the_previous_frame_target_is_masked_on_each_episodes_first_step():
    rollout, _, _, _, _ = collect([[(2, "terminated"), (2, "truncated")], []])
    has_previous = rollout.has_previous.view(5, 2)  # (T, B)
    # env 0: episodes start at steps 0, 2 and 4; env 1 only at step 0.
    assert has_previous[:, 0].tolist() == [False, True, False, True, False]
    assert has_previous[:, 1].tolist() == [False, True, True, True, True]
    # Where there is one, the target is the frame before, downsampled: env 1's frame t-1 has brightness t-1.
    targets = rollout.previous_frames.view(5, 2, 3, 4, 4)
    for t in range(1, 5):
        expected = previous_frame_target(images_to_tensor(np.full((1, RES, RES, 3), t - 1, np.uint8)), 4)
        assert torch.allclose(targets[t, 1], expected[0])


def test_each_rollout_measures_how_many_embedding_dimensions_vary_across_its_frames():
    healthy, *_ = collect([[], []])
    assert 0.0 < healthy.live_dims <= 1.0
    torch.manual_seed(0)
    model = RegionModels(ModelConfig(resolution=RES, embedding_dim=8, hidden_dim=8, decoder_resolution=4), ["r"])
    with torch.no_grad():
        model.encoder.fc.bias.fill_(-1e3)  # every ReLU of the last layer dead: one embedding for every view
    batch = EnvBatch([ScriptedEnv([]), ScriptedEnv([])], seed=0, model=model)
    collapsed = batch.collect(model, "r", 5, torch.Generator().manual_seed(0), lambda *a: None, aux=False)
    assert collapsed.live_dims == 0.0


def test_the_run_log_calls_the_encoder_collapsed_only_after_a_run_of_dead_updates():
    from distnav.train.runlog import COLLAPSED, HEALTH_UPDATES, RunLog

    log = RunLog(None, ["r"], tensorboard=False)

    def updates(live: float, n: int) -> None:
        for _ in range(n):
            log.update({"region": "r", "frames": 0, "live_dims": live})

    updates(0.0, HEALTH_UPDATES - 1)
    assert not log.encoder_collapsed()  # too few updates to judge
    updates(0.0, 1)
    assert log.encoder_collapsed()
    updates(COLLAPSED, 1)  # one update in which enough dimensions varied
    assert not log.encoder_collapsed()
    updates(0.0, HEALTH_UPDATES)
    assert log.encoder_collapsed()
