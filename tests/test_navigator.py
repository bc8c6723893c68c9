"""The navigator: which region head acts, its LSTM state on switching, smoothing, the baseline, batches."""

import inspect

import numpy as np
import pytest
import torch

from distnav.errors import DistnavError
from distnav.model import ModelConfig, RegionModels
from distnav.nav.navigator import Navigator, majority_recent
from distnav.nav.policies import ConstantPolicy, OraclePolicy, RandomPolicy
from distnav.nav.protocols import Policy, Selector
from distnav.nav.selector import SELECTOR_CLASSES, CNNSelector, KNNSelector, MLPSelector, RegionSelector

RES = 16
GOAL = np.array([5.4, 1.4, 0.0], np.float32)


class ScriptedSelector:
    """Answers a fixed sequence of regions, one per call (whatever the embedding)."""

    def __init__(self, region_names, answers):
        self.region_names = region_names
        self.answers = list(answers)

    def predict(self, embeddings, images=None):
        return np.full(len(embeddings), self.answers.pop(0), dtype=np.int64)


def recording(models):
    """Wrap models.act to record (head name, incoming h, last action, outgoing logits) of every call."""
    calls = []
    original = models.act

    def act(name, embedding, goal, hidden, last_action=None, pose=None):
        out = original(name, embedding, goal, hidden, last_action, pose)
        calls.append((name, hidden[0].clone(), last_action, out[0].clone()))
        return out

    models.act = act
    return calls


@pytest.fixture()
def models():
    torch.manual_seed(0)
    return RegionModels(ModelConfig(resolution=RES, hidden_dim=32, embedding_dim=32), ["room_a", "room_b"])


def image(seed=0):
    return np.random.default_rng(seed).integers(0, 255, (RES, RES, 3), dtype=np.uint8)


def test_the_robots_last_action_reaches_the_head(models):
    calls = recording(models)
    nav = Navigator(models, ScriptedSelector(["room_a", "room_b"], [0, 1]), smooth_k=1)
    nav.reset()
    nav.act(image(0), GOAL)
    nav.act(image(1), GOAL, last_action=(0.4, 0.0, 0.0))
    assert calls[0][2] is None and calls[1][2].tolist() == [[pytest.approx(0.4), 0.0, 0.0]]


def test_switches_heads_and_resets_the_entered_heads_state(models):
    calls = recording(models)
    nav = Navigator(models, ScriptedSelector(["room_a", "room_b"], [0, 0, 1, 1, 0]), smooth_k=1, sample=False)
    nav.reset()
    actions = [nav.act(image(step), GOAL) for step in range(5)]
    assert [name for name, *_ in calls] == ["room_a", "room_a", "room_b", "room_b", "room_a"]
    assert actions == [int(logits.argmax()) for *_, logits in calls]  # the selected head's choice is the action
    entering = [h.abs().sum().item() == 0 for _, h, *_ in calls]
    assert entering == [True, False, True, False, True]  # zero state on entering, carried within a visit
    assert nav.selected.tolist() == [0]


def test_keep_rule_resumes_a_heads_state_on_returning(models):
    calls = recording(models)
    nav = Navigator(models, ScriptedSelector(["room_a", "room_b"], [0, 0, 1, 0]), switch_rule="keep", sample=False, smooth_k=1)
    nav.reset()
    saved = []
    for step in range(4):
        nav.act(image(step), GOAL)
        saved.append(torch.from_numpy(nav.hidden["room_a"][0].copy()))
    assert [name for name, *_ in calls] == ["room_a", "room_a", "room_b", "room_a"]
    assert torch.equal(calls[3][1], saved[1]) and saved[1].abs().sum() > 0  # room_a resumes where it left off
    nav.reset()
    assert all(not h.any() for h, _ in nav.hidden.values())


def test_smoothing_acts_with_the_majority_of_the_last_k_answers(models):
    calls = recording(models)
    answers = [0, 1, 0, 1, 1, 0, 0]
    nav = Navigator(models, ScriptedSelector(["room_a", "room_b"], answers), smooth_k=3)
    nav.reset()
    used = []
    for step in range(len(answers)):
        nav.act(image(step), GOAL)
        used.append(int(nav.selected[0]))
    # windows: [0] [1,0] [0,1,0] [1,0,1] [1,1,0] [0,1,1] [0,0,1]; a tie goes to the most recent answer.
    assert used == [0, 1, 0, 1, 1, 1, 0]
    assert [n for n, *_ in calls] == ["room_a", "room_b", "room_a", "room_b", "room_b", "room_b", "room_a"]
    assert nav.raw.tolist() == [0]


def test_majority_recent_pure():
    history = np.array([[2, 1, 1, 2], [0, 1, 2, 3], [3, 3, 0, 0]])
    count = np.array([4, 4, 2])
    assert majority_recent(history, count, 4).tolist() == [2, 0, 3]


def test_baseline_has_one_head_and_no_selector():
    torch.manual_seed(0)
    models = RegionModels(ModelConfig(resolution=RES, hidden_dim=32, embedding_dim=32), ["all"])
    calls = recording(models)
    nav = Navigator(models, sample=False)
    nav.reset()
    actions = []
    for step in range(4):
        actions.append(nav.act(image(step), GOAL))
        assert nav.selected.tolist() == [0] and nav.raw.tolist() == [0]
    assert not nav.has_selector and nav.region_names == ["all"]
    assert [name for name, *_ in calls] == ["all"] * 4  # the one head acts every step
    assert actions == [int(logits.argmax()) for *_, logits in calls]
    entering = [h.abs().sum().item() == 0 for _, h, *_ in calls]
    assert entering == [True, False, False, False]  # never "switched into" again: its state carries on


def test_bad_combinations_are_refused(models):
    with pytest.raises(DistnavError, match="needs a selector"):
        Navigator(models)
    with pytest.raises(DistnavError, match="without a model: hall"):
        Navigator(models, ScriptedSelector(["room_a", "hall"], []))
    with pytest.raises(DistnavError, match="switch rule"):
        Navigator(models, ScriptedSelector(["room_a", "room_b"], []), switch_rule="carry")
    nav = Navigator(models, ScriptedSelector(["room_a", "room_b"], [0]))
    nav.reset(batch=2)
    with pytest.raises(ValueError, match="act_batch"):
        nav.act(image(), GOAL)


class EmbeddingSelector:
    """Region from the sign of the first embedding entry: a deterministic function of the image."""

    region_names = ["room_a", "room_b"]

    def predict(self, embeddings, images=None):
        return (embeddings[:, 0] > embeddings[:, 0].new_tensor(0.05)).long().numpy()


def test_a_batch_steps_like_separate_robots(models):
    # Greedy actions, a selector that depends on the image: rows of a batch act as they would alone.
    frames = [[image(10 * r + t) for r in range(3)] for t in range(6)]
    batch = Navigator(models, EmbeddingSelector(), sample=False)
    batch.reset(batch=3)
    together, chosen = [], []
    for f in frames:
        together.append(batch.act_batch(np.stack(f), np.stack([GOAL] * 3)))
        chosen.extend(batch.selected.tolist())
    together = np.stack(together)
    assert set(chosen) == {0, 1}  # both heads act within the batch
    alone = []
    for r in range(3):
        nav = Navigator(models, EmbeddingSelector(), sample=False)
        nav.reset()
        alone.append([nav.act(f[r], GOAL) for f in frames])
    assert np.array_equal(together.T, np.array(alone))
    # Stepping a subset of rows leaves the others' state alone.
    batch.reset(batch=3)
    batch.act_batch(np.stack(frames[0]), np.stack([GOAL] * 3))
    before = {k: (h.copy(), c.copy()) for k, (h, c) in batch.hidden.items()}
    batch.act_batch(np.stack(frames[1][:1]), GOAL[None], rows=np.array([1]))
    for k, (h, _) in batch.hidden.items():
        assert np.array_equal(h[[0, 2]], before[k][0][[0, 2]])


def test_sampling_is_seeded(models):
    def run(seed):
        nav = Navigator(models, ScriptedSelector(["room_a", "room_b"], [0] * 30), seed=seed)
        nav.reset()
        return [nav.act(image(t), GOAL) for t in range(30)]

    assert run(1) == run(1)
    assert run(1) != run(2)


def test_a_navigator_votes_over_the_selectors_last_five_answers_unless_told_otherwise(models):
    """One flicker of the selector (0, 0, 0, 1) does not switch heads by default; with smooth_k=1 it does."""
    answers = [0, 0, 0, 1]
    chosen = {}
    for name, kwargs in (("default", {}), ("per-frame", {"smooth_k": 1})):
        nav = Navigator(models, ScriptedSelector(["room_a", "room_b"], answers), **kwargs)
        nav.reset()
        chosen[name] = []
        for t in range(len(answers)):
            nav.act(image(t), GOAL)
            chosen[name].append(int(nav.selected[0]))
        assert int(nav.raw[0]) == 1
    assert chosen == {"default": [0, 0, 0, 0], "per-frame": [0, 0, 0, 1]}


class ImageSelector:
    """Region from the mean brightness of the image itself (as the cnn kind reads views, not embeddings)."""

    region_names = ["room_a", "room_b"]

    def __init__(self):
        self.calls = []

    def predict(self, embeddings, images=None):
        self.calls.append((embeddings.shape, None if images is None else images.shape))
        return (images.reshape(len(images), -1).mean(axis=1) > 127).astype(np.int64)


def test_the_navigator_gives_every_selector_the_embeddings_and_the_images(models):
    selector = ImageSelector()
    nav = Navigator(models, selector, smooth_k=1)
    nav.reset(batch=2)
    dark, bright = np.zeros((RES, RES, 3), np.uint8), np.full((RES, RES, 3), 255, np.uint8)
    nav.act_batch(np.stack([dark, bright]), np.stack([GOAL] * 2))
    assert selector.calls == [((2, 32), (2, RES, RES, 3))]
    assert nav.selected.tolist() == [0, 1] and nav.raw.tolist() == [0, 1]


def test_navigator_reference_policies_and_selectors_satisfy_the_protocols(models):
    # Policies: the navigator (with and without a selector) and every reference policy.
    with_selector = Navigator(models, ScriptedSelector(["room_a", "room_b"], []))
    torch.manual_seed(0)
    baseline = Navigator(RegionModels(ModelConfig(resolution=RES, hidden_dim=32, embedding_dim=32), ["all"]))
    references = [OraclePolicy([]), RandomPolicy(), ConstantPolicy(0)]
    for policy in [with_selector, baseline, *references]:
        assert isinstance(policy, Policy), type(policy).__name__
        act = inspect.signature(policy.act_batch).parameters
        assert list(act)[:4] == ["images", "goals", "rows", "last_actions"], type(policy).__name__
        assert list(inspect.signature(policy.reset).parameters)[:2] == ["batch", "seed"], type(policy).__name__
    assert with_selector.has_selector and with_selector.region_names == ["room_a", "room_b"]
    assert not baseline.has_selector
    for policy in references:
        assert policy.has_selector is False and policy.selected is None and list(policy.region_names) == []
    # Selectors: every kind (and the scripted ones above) takes both the embeddings and the images.
    assert set(SELECTOR_CLASSES.values()) == {KNNSelector, MLPSelector, CNNSelector}
    for cls in SELECTOR_CLASSES.values():
        assert issubclass(cls, RegionSelector)
        assert isinstance(cls(["room_a", "room_b"]), Selector), cls.__name__
        assert list(inspect.signature(cls.predict).parameters)[1:3] == ["embeddings", "images"], cls.__name__
    for selector in (ScriptedSelector(["room_a"], []), EmbeddingSelector(), ImageSelector()):
        assert isinstance(selector, Selector)
        assert list(inspect.signature(selector.predict).parameters)[:2] == ["embeddings", "images"]
    assert not isinstance(object(), Selector) and not isinstance(KNNSelector(["a"]), Policy)
