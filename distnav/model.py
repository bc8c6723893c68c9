"""The local region model (paper Fig. 3 and 5): one shared encoder, one shared decoder, a head per region.

* :class:`Encoder` — (B, 3, H, W) image → (B, 256) embedding. A 4×4 stride-4 "patchify"
  convolution, then 3×3 stride-2 convolutions until the feature map is 4×4 (or smaller), then a
  fully connected layer. 64² uses 3 convolutions, 128² 4 and 256² 5; the number of layers follows
  the resolution, so the same code serves the paper's 256² and the CPU profile's 64².
* :class:`Decoder` — the auxiliary task: embedding of s_n plus the last action a_{n-1}
  (x_r, y_r, θ_r) → the previous frame s_{n-1}, through transposed convolutions. It reconstructs
  the previous frame area-downsampled to ``decoder_resolution`` (default 32²): the decoder's cost
  then stays the same at every input size, and the coarse layout (walls, doors, floor) it must
  predict survives the downsampling.
* :class:`RegionHead` — FC over [embedding, goal] → LSTM cell → actor (3 logits) and critic.
  The goal (x, y, θ) in the global frame enters as (x / goal_scale, y / goal_scale, cos θ, sin θ):
  coordinates of order one and a heading without the 2π jump. With ``goal_frame="robot"`` the goal is
  first expressed in the robot's frame (x forward, y left, θ relative) from the robot's pose (PointNav's
  GPS+compass goal; :func:`robot_frame`), so the head reads where the target lies from where it stands; with
  ``goal_format="polar"`` its position enters as (ρ / goal_scale, cos φ, sin φ), distance and bearing
  (:func:`polar_features`, habitat-lab's PointNav format). With ``head_last_action`` the last
  action's displacement (x_r, y_r, θ_r) enters too — zeros after a blocked forward, so the head can
  tell that it hit something (the paper gives it to the decoder only; Mirowski et al. 2017 feed the
  last action to the LSTM).
* :class:`RegionModels` — the container: ``encoder``, ``decoder`` (None without the auxiliary
  task) and ``heads[name]``, with the small inference API navigation uses (``embed``, ``act``,
  ``initial_hidden``; :func:`distnav.runs.load_models` loads them from a checkpoint).
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from distnav.config import ModelConfig
from distnav.errors import DistnavError
from distnav.precision import autocast, memory_format, resolve_precision

Hidden = tuple[torch.Tensor, torch.Tensor]
"""LSTM state (h, c), each (B, hidden_dim) float32."""


def images_to_tensor(images: Any) -> torch.Tensor:
    """(B, H, W, 3) uint8 array or tensor → (B, 3, H, W) float in [0, 1]: float32 (contiguous), or, inside a
    CPU bf16 autocast region, bfloat16 in channels-last order (what oneDNN's bf16 convolutions read; the
    first convolution would cast it anyway, so one conversion instead of two)."""
    x = torch.as_tensor(np.asarray(images) if not isinstance(images, torch.Tensor) else images)
    if x.ndim != 4 or x.shape[-1] != 3:
        raise ValueError(f"expected images of shape (B, H, W, 3), got {tuple(x.shape)}")
    nchw = x.permute(0, 3, 1, 2)  # a view: channels-last strides
    if torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16:
        return torch.mul(nchw, _INV_255_BF16)  # one kernel: uint8 → bf16, scaled
    # Made contiguous while still one byte a value, then converted: faster than converting the strided view.
    return nchw.contiguous().float().div_(255.0)


_INV_255_BF16 = torch.tensor(1.0 / 255.0, dtype=torch.bfloat16)


class Encoder(nn.Module):
    """CNN from (B, 3, R, R) float images in [0, 1] to a (B, embedding_dim) embedding."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        channels = list(cfg.encoder_channels)
        layers: list[nn.Module] = [nn.Conv2d(3, channels[0], kernel_size=4, stride=4), nn.ReLU()]
        size, c_in, k = cfg.resolution // 4, channels[0], 1
        while size > 4:
            c_out = channels[min(k, len(channels) - 1)]
            layers += [nn.Conv2d(c_in, c_out, kernel_size=3, stride=2, padding=1), nn.ReLU()]
            size, c_in, k = (size + 1) // 2, c_out, k + 1
        self.convs = nn.Sequential(*layers)
        self.feature_shape = (c_in, size, size)
        self.fc = nn.Linear(c_in * size * size, cfg.embedding_dim)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return F.relu(self.fc(self.convs(images).flatten(1)))


class Decoder(nn.Module):
    """Auxiliary decoder: (embedding, last action) → previous frame, (B, 3, T, T) in [0, 1], T = target_resolution."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.start_channels = 64
        self.fc = nn.Linear(cfg.embedding_dim + 3, self.start_channels * 4 * 4)
        layers: list[nn.Module] = []
        size, c_in = 4, self.start_channels
        while size < cfg.target_resolution:
            last = size * 2 >= cfg.target_resolution
            c_out = 3 if last else max(16, c_in // 2)
            layers.append(nn.ConvTranspose2d(c_in, c_out, kernel_size=4, stride=2, padding=1))
            if not last:
                layers.append(nn.ReLU())
            size, c_in = size * 2, c_out
        if not layers:  # target 4×4: one 1×1 transposed convolution to the three colours
            layers.append(nn.ConvTranspose2d(c_in, 3, kernel_size=1))
        self.deconvs = nn.Sequential(*layers)

    def forward(self, embedding: torch.Tensor, last_action: torch.Tensor) -> torch.Tensor:
        x = F.relu(self.fc(torch.cat([embedding, last_action], dim=1)))
        return torch.sigmoid(self.deconvs(x.view(-1, self.start_channels, 4, 4)))


def goal_features(goal: torch.Tensor, goal_scale: float) -> torch.Tensor:
    """(B, 3) global goal (x, y, θ) in metres/radians → (B, 4) (x/s, y/s, cos θ, sin θ)."""
    return torch.stack([goal[:, 0] / goal_scale, goal[:, 1] / goal_scale, goal[:, 2].cos(), goal[:, 2].sin()], 1)


def polar_features(goal: torch.Tensor, goal_scale: float) -> torch.Tensor:
    """(B, 3) goal (x, y, θ) in the robot's frame → (B, 5) (ρ/s, cos φ, sin φ, cos θ, sin θ), ρ and φ the
    distance and bearing of (x, y); (0, 0) for the bearing at ρ = 0. No atan2 or hypot: ONNX has neither."""
    rho = (goal[:, 0] ** 2 + goal[:, 1] ** 2).sqrt()
    safe = rho.clamp_min(1e-6)
    return torch.stack([rho / goal_scale, goal[:, 0] / safe, goal[:, 1] / safe, goal[:, 2].cos(), goal[:, 2].sin()], 1)


def robot_frame(goal: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
    """(B, 3) global goal and (B, 3) robot pose (x, y, θ) → (B, 3) the goal in the robot's frame
    (x_r forward, y_r left, θ − θ_robot)."""
    dx, dy = goal[:, 0] - pose[:, 0], goal[:, 1] - pose[:, 1]
    cos, sin = pose[:, 2].cos(), pose[:, 2].sin()
    return torch.stack([cos * dx + sin * dy, cos * dy - sin * dx, goal[:, 2] - pose[:, 2]], 1)


class RegionHead(nn.Module):
    """One region's policy: FC([embedding, goal(, last action)]) → LSTM cell → actor logits and critic value."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.goal_scale = cfg.goal_scale
        self.robot_frame = cfg.goal_frame == "robot"
        self.polar = cfg.goal_format == "polar"
        self.uses_last_action = cfg.head_last_action
        extra = 3 if cfg.head_last_action else 0
        self.fc = nn.Linear(cfg.embedding_dim + (5 if self.polar else 4) + extra, cfg.hidden_dim)
        self.lstm = nn.LSTMCell(cfg.hidden_dim, cfg.hidden_dim)
        self.actor = nn.Linear(cfg.hidden_dim, cfg.num_actions)
        self.critic = nn.Linear(cfg.hidden_dim, 1)
        # A near-uniform first policy and zero LSTM biases (as in the A3C reference implementations).
        nn.init.normal_(self.actor.weight, std=0.01)
        nn.init.zeros_(self.actor.bias)
        nn.init.zeros_(self.lstm.bias_ih)
        nn.init.zeros_(self.lstm.bias_hh)

    def forward(
        self, embedding: torch.Tensor, goal: torch.Tensor, hidden: Hidden, last_action: torch.Tensor | None = None,
        pose: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, Hidden]:
        """→ logits (B, A), value (B,), new hidden. ``last_action`` (B, 3) is read only by a head built with
        ``head_last_action`` (None there: zeros, as after a reset); ``pose`` (B, 3), the robot's (x, y, θ),
        only by one built with ``goal_frame="robot"``, which needs it."""
        h, c = self.lstm(self._lstm_input(embedding, goal, last_action, pose), hidden)
        return self.actor(h), self.critic(h).squeeze(1), (h, c)

    def sequence(self, embeddings: torch.Tensor, goals: torch.Tensor, hidden: Hidden, last_actions: torch.Tensor,
                 poses: torch.Tensor, keep: torch.Tensor, fused: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`forward` over T steps of B episodes at once — (T, B, ·) inputs, ``keep`` (T, B) 0 where an
        episode ended after that step (its next step starts from a zero state) → logits (T, B, A), values (T, B).
        The same numbers as T calls of :meth:`forward` (to float rounding): the FC and the outputs over all T·B
        rows at once, the LSTM cell's weights run by torch's fused LSTM over each stretch of steps in which no
        episode ends, the state masked between stretches (PPO's epochs replay rollouts with it). ``fused=False``:
        the cell a step, as :meth:`forward` runs it (`make bench` compares the two)."""
        T, B = embeddings.shape[:2]
        x = self._lstm_input(embeddings.reshape(T * B, -1), goals.reshape(T * B, 3),
                             last_actions.reshape(T * B, 3), poses.reshape(T * B, 3)).view(T, B, -1)
        if not fused:
            h, c = hidden
            steps = []
            for t in range(T):
                h, c = self.lstm(x[t], (h, c))
                steps.append(h)
                h, c = h * keep[t].unsqueeze(1), c * keep[t].unsqueeze(1)
            states = torch.stack(steps).view(T * B, -1)
            return self.actor(states).view(T, B, -1), self.critic(states).view(T, B)
        weights = [self.lstm.weight_ih, self.lstm.weight_hh, self.lstm.bias_ih, self.lstm.bias_hh]
        h, c = hidden[0].unsqueeze(0), hidden[1].unsqueeze(0)
        stretches, start = [], 0
        ends = set((keep < 1).any(1).nonzero().flatten().tolist())  # steps after which some episode's state is zeroed
        for end in sorted(ends | {T - 1}):
            out, h, c = torch._VF.lstm(x[start:end + 1], (h, c), weights, True, 1, 0.0, self.training, False, False)
            stretches.append(out)
            mask = keep[end].view(1, B, 1)
            h, c, start = h * mask, c * mask, end + 1
        states = torch.cat(stretches).view(T * B, -1)
        return self.actor(states).view(T, B, -1), self.critic(states).view(T, B)

    def _lstm_input(self, embedding: torch.Tensor, goal: torch.Tensor, last_action: torch.Tensor | None,
                    pose: torch.Tensor | None) -> torch.Tensor:
        """(N, ·) rows → the LSTM cell's input, FC([embedding, goal features(, last action)])."""
        if self.robot_frame:
            if pose is None:
                raise ValueError("this head reads its goal in the robot's frame: it needs the robot's pose")
            goal = robot_frame(goal, pose.to(goal.dtype))
        inputs = [embedding, (polar_features if self.polar else goal_features)(goal, self.goal_scale)]
        if self.uses_last_action:
            inputs.append(embedding.new_zeros(len(embedding), 3) if last_action is None else last_action)
        return F.relu(self.fc(torch.cat(inputs, dim=1)))


class RegionModels(nn.Module):
    """Every region model of a run: the shared ``encoder`` and ``decoder`` and one head per region.

    In training this object lives in shared memory and each worker keeps a local copy of the
    parts it uses (see distnav.train.worker). For navigation it is the inference API::

        models = distnav.runs.load_models("runs/task1/shaped/regional/checkpoint.pt")
        emb = models.embed(images)                           # (B, H, W, 3) uint8 → (B, 256)
        hidden = models.initial_hidden(len(images))
        logits, value, hidden = models.act("corridor", emb, goal, hidden)
    """

    def __init__(self, cfg: ModelConfig, region_names: list[str]):
        super().__init__()
        self.config = cfg
        self.encoder = Encoder(cfg)
        self.decoder = Decoder(cfg) if cfg.aux else None
        self.heads = nn.ModuleDict({name: RegionHead(cfg) for name in region_names})
        self.precision = "fp32"
        """The precision :meth:`embed` and :meth:`act` compute in ('fp32' or 'bf16'; see :meth:`use_precision`)."""

    def use_precision(self, precision: str) -> "RegionModels":
        """Compute :meth:`embed` and :meth:`act` in ``precision`` ('auto', 'fp32', 'bf16'; distnav.precision):
        weights stay fp32, outputs are fp32. → self."""
        self.precision = resolve_precision(precision)[0]
        # torch's stubs for Module.to omit its memory_format= form (documented, and what this calls)
        return self.to(memory_format=memory_format(self.precision))  # type: ignore[call-overload]

    @property
    def region_names(self) -> list[str]:
        return list(self.heads.keys())

    def shared_modules(self) -> list[nn.Module]:
        """The modules every region uses: the encoder, and the decoder when there is one."""
        return [self.encoder] + ([self.decoder] if self.decoder is not None else [])

    def region_modules(self, name: str) -> list[nn.Module]:
        """What a worker of region ``name`` trains: the shared modules and that region's head."""
        return self.shared_modules() + [self.head(name)]

    def head(self, name: str) -> RegionHead:
        if name not in self.heads:
            raise DistnavError(f"no region model named '{name}' (regions: {', '.join(self.region_names)})")
        return cast(RegionHead, self.heads[name])  # heads holds RegionHeads only (__init__)

    # ---------------------------------------------------------------------------------------- inference API
    def embed(self, images: Any) -> torch.Tensor:
        """(B, H, W, 3) uint8 ndarray or tensor → (B, embedding_dim) float32 embedding."""
        with autocast(self.precision):
            return self.encoder(images_to_tensor(images)).float()

    def act(
        self, name: str, embedding: torch.Tensor, goal: Any, hidden: Hidden, last_action: Any = None,
        pose: Any = None,
    ) -> tuple[torch.Tensor, torch.Tensor, Hidden]:
        """Region ``name``'s policy: → logits (B, 3), value (B,), new hidden. ``goal`` is (B, 3) x, y, θ;
        ``last_action`` (B, 3) x_r, y_r, θ_r, read by heads built with ``head_last_action``; ``pose`` (B, 3)
        the robot's x, y, θ, read (and needed) by heads built with ``goal_frame="robot"``."""
        with autocast(self.precision):
            logits, value, (h, c) = self.head(name)(embedding, _rows3(goal), hidden,
                                                    None if last_action is None else _rows3(last_action),
                                                    None if pose is None else _rows3(pose))
        return logits.float(), value.float(), (h.float(), c.float())

    def reconstruct(self, embedding: torch.Tensor, last_action: torch.Tensor) -> torch.Tensor:
        """The decoder's estimate of the previous frame, (B, 3, T, T) in [0, 1]."""
        if self.decoder is None:
            raise RuntimeError("this model was built without the auxiliary decoder (aux=False)")
        return self.decoder(embedding, last_action)

    def initial_hidden(self, batch: int) -> Hidden:
        """Zero LSTM state for ``batch`` episodes."""
        zeros = torch.zeros(batch, self.config.hidden_dim)
        return zeros, zeros.clone()


def _rows3(values: Any) -> torch.Tensor:
    """An array or tensor of (x, y, θ) triples → a (B, 3) float32 tensor."""
    values = values if isinstance(values, torch.Tensor) else torch.as_tensor(np.asarray(values, dtype=np.float32))
    return values.reshape(-1, 3).float()


def previous_frame_target(images: torch.Tensor, resolution: int) -> torch.Tensor:
    """(B, 3, H, W) float previous frames → the decoder's target, area-downsampled to (B, 3, r, r)."""
    size = images.shape[-1]
    if size == resolution and images.shape[-2] == resolution:
        return images
    if size % resolution == 0 and images.shape[-2] == size:
        k = size // resolution  # whole k × k blocks
        if images.is_contiguous():
            return F.avg_pool2d(images, k)
        # Channels-last (the bf16 path): the block means as a depthwise convolution with weights 1/k², the
        # same numbers as average pooling and ~5× faster in that layout (on contiguous images, ~20× slower).
        weight = torch.full((images.shape[1], 1, k, k), 1.0 / (k * k), dtype=images.dtype)
        return F.conv2d(images, weight, stride=k, groups=images.shape[1])
    return F.adaptive_avg_pool2d(images, resolution)


def count_flops(model: RegionModels, region: str | None = None) -> dict[str, int]:
    """Multiply-adds ×2 of one frame's forward pass, per part: encoder, decoder, head (one region)."""
    region = region or model.region_names[0]
    counts: dict[str, int] = {}

    def hook_for(part):
        def hook(module, inputs, output):
            out = output[0] if isinstance(output, tuple) else output
            if isinstance(module, (nn.Conv2d, nn.ConvTranspose2d)):
                k = module.kernel_size[0] * module.kernel_size[1]
                if isinstance(module, nn.Conv2d):
                    macs = out[0].numel() * module.in_channels * k
                else:  # each input pixel scatters into k output pixels per output channel
                    macs = inputs[0][0].numel() * module.out_channels * k
            elif isinstance(module, nn.Linear):
                macs = module.in_features * module.out_features
            elif isinstance(module, nn.LSTMCell):
                macs = 4 * module.hidden_size * (module.input_size + module.hidden_size)
            else:
                return
            counts[part] = counts.get(part, 0) + 2 * macs

        return hook

    handles = []
    parts = {"encoder": model.encoder, "head": model.head(region)}
    if model.decoder is not None:
        parts["decoder"] = model.decoder
    for part, module in parts.items():
        for m in module.modules():
            handles.append(m.register_forward_hook(hook_for(part)))
    with torch.no_grad():
        r = model.config.resolution
        emb = model.embed(torch.zeros(1, r, r, 3, dtype=torch.uint8))
        model.act(region, emb, torch.zeros(1, 3), model.initial_hidden(1), pose=torch.zeros(1, 3))
        if model.decoder is not None:
            model.reconstruct(emb, torch.zeros(1, 3))
    for h in handles:
        h.remove()
    return counts
