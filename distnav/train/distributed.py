"""Training on several machines: one trainer per machine (a *rank*), launched by ``torchrun``.

Each rank runs the workers dealt to it (:func:`deal_workers`) with its own Hogwild shared memory and
observation cache, exactly as one machine does alone. Between machines the model stays one model:
every ``sync_interval`` seconds each rank's trainer all-reduces what its workers changed since the
last synchronisation — the encoder and decoder on every rank, a head on the ranks that train it —
and every rank applies the **sum** of those changes (``sync_mode: sum``; :class:`ParameterSync`):
Hogwild across machines, each rank's updates arriving at the others up to one interval late, where
averaging them (local SGD, ``sync_mode: average``) moved the shared encoder half as far per frame
with two ranks and learned Task 1 worse (docs/distributed.md). What the workers write while
the collective runs is kept, not lost. Heads trained on one rank reach the others the same way, so
every rank, and rank 0's checkpoint, holds every head. The optimizer's moments stay per rank (like
the Hogwild workers of one machine, which share one optimizer, each rank's optimizer sees its own
workers' gradients).

The same exchange carries the counters (frames, episodes, ...: each rank adds the others'
increments, so budgets are counted over the whole run on every rank), the episodes (to rank 0)
and the stop decision (:class:`RankSync`). Between two exchanges a rank trains at most its share of
the frames the run had left (distnav.train.budget.FrameShare), so the run keeps its frame budget.
One machine alone has :class:`OneRank`, which exchanges nothing. Only :mod:`torch.distributed` is
used: gloo on CPUs, NCCL where CUDA is present.
"""

from __future__ import annotations

import dataclasses
import hashlib
import datetime
import os
import threading
import time
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist

from distnav.errors import DistnavError
from distnav.train_config import SYNC_MODES

COLLECTIVE_TIMEOUT_S = 45.0
"""A collective that waits longer than this (a rank died, its machine is gone) raises, so no rank hangs."""


@dataclass(frozen=True)
class RankInfo:
    """Where this process stands in a ``torchrun`` launch."""

    rank: int
    world_size: int

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def launched_by_torchrun() -> RankInfo | None:
    """The rank and world size torchrun exported (``RANK``, ``WORLD_SIZE``); None when not launched by it, or
    launched as one process (then training is exactly single-machine training)."""
    if "RANK" not in os.environ or "WORLD_SIZE" not in os.environ:
        return None
    world = int(os.environ["WORLD_SIZE"])
    return RankInfo(int(os.environ["RANK"]), world) if world > 1 else None


def share_cores_as_one_machine() -> None:
    """In a worker process: where torchrun started several ranks on this machine (``LOCAL_WORLD_SIZE`` > 1), leave
    the rank's session for one of its own. torchrun starts each rank in a new session, and Linux shares the cores
    fairly between sessions (autogroup): a rank of two workers got the CPU of a rank of one, each of its workers
    half as much (measured: the one-worker rank's region trained on 2.5× the frames of each other region). With
    a session each, every worker of every rank gets an equal share, as the workers of one run do."""
    if int(os.environ.get("LOCAL_WORLD_SIZE", "1")) > 1:
        os.setsid()


def init_process_group(info: RankInfo, timeout_s: float = COLLECTIVE_TIMEOUT_S) -> None:
    """Join the run's process group (gloo on CPUs, NCCL with CUDA); a rendezvous that cannot form is one error line."""
    backend = "nccl" if torch.cuda.is_available() else "gloo"
    try:
        dist.init_process_group(backend, timeout=datetime.timedelta(seconds=timeout_s))
    except Exception as err:  # torch raises several types for an unreachable store or a missing peer
        raise DistnavError(f"rank {info.rank} of {info.world_size}: the process group did not form "
                           f"({type(err).__name__}: {str(err).splitlines()[0] if str(err) else 'no detail'})") from err


def deal_workers(specs: list, num_heads: int, world_size: int, by_head: bool) -> list[list]:
    """The run's workers (its single-machine list, each with a ``head_index``) dealt to ``world_size`` ranks and
    numbered again over the whole run. ``by_head`` (the regional method, at least as many regions as ranks):
    rank r takes every worker of the heads r, r + N, r + 2N, … (N ranks), so a head lives on one rank.
    Otherwise (the baseline's one model, or more ranks than regions) the workers are dealt one by one, and a
    rank left without one gets a copy of worker r mod W: all ranks get work, a head then trains on several."""
    if by_head and world_size <= num_heads:
        dealt = [[s for s in specs if s.head_index % world_size == r] for r in range(world_size)]
    elif len(specs) >= world_size:
        dealt = [specs[r::world_size] for r in range(world_size)]
    else:
        dealt = [[specs[r % len(specs)]] for r in range(world_size)]
    numbered, rank = [], 0
    for share in dealt:
        numbered.append([dataclasses.replace(s, rank=rank + i) for i, s in enumerate(share)])
        rank += len(share)
    return numbered


class ParameterSync:
    """Keeps a model one model over the ranks: one all-reduce of one flat fp32 buffer per synchronisation.

    ``owned[k]`` says whether this rank trains parameter k. Every rank holds ``base``, the parameters after the
    last synchronisation (the same bits everywhere: rank 0's are broadcast at the start).

    * ``sum`` (the default): each rank sends what its workers changed since then, ``p − base``; the new
      parameters are ``base + Σ_ranks (p_r − base)`` — every rank's updates applied, as the Hogwild workers of
      one machine apply all of theirs to one copy; across machines they arrive up to one interval late.
    * ``average`` (local SGD, model averaging): ``base + Σ_ranks w_r (p_r − base)`` with w = 1 / (ranks training
      the parameter): the mean of the ranks' changes. Measured worse (docs/distributed.md): with two
      ranks the shared encoder moves half as far per frame as on one machine.

    Either way each rank then adds what its workers wrote while the collective ran (kept, not lost; nothing
    written: exactly the new base, the same bits on every rank). A head trained on one rank reaches every rank
    unchanged, so every rank, and rank 0's checkpoint, holds every head."""

    def __init__(self, parameters: list[torch.Tensor], owned: list[bool], mode: str = SYNC_MODES[0]):
        if mode not in SYNC_MODES:
            raise DistnavError(f"sync mode: one of {', '.join(SYNC_MODES)}, got {mode!r}")
        self.parameters, self.mode = parameters, mode
        owned_t = torch.tensor([1.0 if o else 0.0 for o in owned])
        owners = owned_t.clone()
        dist.all_reduce(owners)  # how many ranks train each parameter
        if bool((owners == 0).any()):
            raise DistnavError("parameter synchronisation: a parameter no rank trains")
        weights = (owned_t / owners if mode == "average" else owned_t).tolist()
        self.weights = torch.cat([torch.full((p.numel(),), w) for p, w in zip(parameters, weights)])
        self.numel = len(self.weights)
        with torch.no_grad():  # one starting point on every rank (a fresh model or the same checkpoint)
            mine = self.flat()
            self.base = mine.clone()
            dist.broadcast(self.base, src=0)
            self._write(self.base, mine)

    @property
    def bytes(self) -> int:
        """What one rank sends per synchronisation (fp32)."""
        return 4 * self.numel

    def flat(self) -> torch.Tensor:
        """Every parameter, one flat fp32 copy."""
        return torch.cat([p.detach().reshape(-1).float() for p in self.parameters])

    def _write(self, new: torch.Tensor, sent: torch.Tensor) -> None:
        """Set the parameters to ``new`` + what the workers wrote since ``sent`` was copied."""
        offset = 0
        for p in self.parameters:
            n = p.numel()
            written = p.detach().reshape(-1).float() - sent[offset: offset + n]
            p.copy_((new[offset: offset + n] + written).view_as(p))
            offset += n

    def synchronise(self) -> None:
        with torch.no_grad():
            sent = self.flat()
            change = (sent - self.base) * self.weights
            dist.all_reduce(change)  # the same numbers on every rank
            self.base += change
            self._write(self.base, sent)


def model_sync(models, heads_trained: set[str], mode: str = SYNC_MODES[0]) -> ParameterSync:
    """The synchronisation of every parameter of ``models`` (RegionModels), owned where this rank trains it: the
    shared modules, and the heads in ``heads_trained`` (what a worker of each of those regions trains)."""
    trained = {id(p) for name in heads_trained for module in models.region_modules(name) for p in module.parameters()}
    parameters = list(models.parameters())
    return ParameterSync(parameters, [id(p) in trained for p in parameters], mode)


def all_sum(values: list[int]) -> list[int]:
    """Element-wise sum over the ranks of integer counters (int64)."""
    t = torch.tensor(values, dtype=torch.int64)
    dist.all_reduce(t)
    return t.tolist()


ENDINGS = ("", "budget", "interrupted", "failed")
"""How a rank's part of the run ends, as the code it sends (the worst code any rank sends is the run's)."""


class OneRank:
    """The rank synchroniser of a run on one machine: nothing to exchange, every stop this process's own."""

    connected = False

    def describe(self, shares, heads: list[str]) -> list[str]:
        return []

    def step(self, ended: tuple[str, str] | None) -> tuple[str, str] | None:
        return ended

    def finish(self, ended: tuple[str, str], echo) -> tuple[str, str] | None:
        return None

    def close(self) -> None:
        pass


class RankSync:
    """One rank's side of the synchronisation of a multi-rank run: parameters, counters, episodes, the stop.

    Every :meth:`exchange` runs the same four collectives on every rank, in order: each rank's ending code
    (all-gather), the parameters, the counters' increments (all-reduce), the new episode rows
    (gathered to rank 0, which writes them). After it the counters hold the run's counts, and this rank's
    :class:`~distnav.train.budget.FrameShare` its share of the frames left. :meth:`step` runs one every
    ``interval`` seconds, or at once when this rank's part of the run ended, so each stop is decided together."""

    def __init__(self, info: RankInfo, models, heads_trained: set[int], counters, log, mode: str, share,
                 interval: float, clock=time.time):
        self.info, self.counters, self.log, self.share = info, counters, log, share
        self.interval, self.clock = interval, clock
        self.params = model_sync(models, {models.region_names[h] for h in heads_trained}, mode)
        self.mode = mode
        self.known = counters.flat()  # the counts every rank already has
        self.share.renew(self.known[0])
        self.next_at: float | None = None  # set by the first step: the watch loop's start
        self.connected = True
        self.seconds = 0.0  # spent in exchanges
        self.count = 0
        self.store = _rendezvous_store()
        self._stopping = threading.Event()
        self._heart = None
        if self.store is not None:  # a heartbeat, so that a rank that stops answering can be named
            self._heart = threading.Thread(target=self._beat, daemon=True, name="distnav-heartbeat")
            self._heart.start()

    def describe(self, shares, heads: list[str]) -> list[str]:
        """The line the run starts with: the ranks, how often they synchronise, what each trains."""
        return [f"{len(shares)} ranks, parameters synchronised ({self.mode}) every {self.interval:g} s "
                f"({self.params.bytes / 2**20:.1f} MiB): " + "; ".join(
                    f"rank {r}: " + ", ".join(sorted({s.head for s in share}, key=heads.index))
                    for r, share in enumerate(shares))]

    def step(self, ended: tuple[str, str] | None) -> tuple[str, str] | None:
        """Synchronise when one is due, or at once when this rank's part ended (``ended``); → (status, reason) of
        the run when some rank's part ended, else None."""
        now = self.clock()
        if self.next_at is None:
            self.next_at = now + self.interval
        if ended is None and now < self.next_at:
            return None
        ended = self._exchange(ended)
        self.next_at = self.clock() + self.interval
        return ended

    def finish(self, ended: tuple[str, str], echo) -> tuple[str, str] | None:
        """The last exchange, after this rank's workers stopped (their last updates, counters and episodes), then
        this rank's line of statistics; → (status, reason) when the run failed (another rank, or this exchange)."""
        if not self.connected:
            return None
        outcome = self._exchange(ended, final=True)
        if self.connected:
            echo(f"rank {self.info.rank}: {self.count} synchronisations, "
                 f"{1000 * self.seconds / max(self.count, 1):.0f} ms each; parameters after the last: {self.digest()}")
        return outcome if outcome is not None and outcome[0] == "failed" else None

    def _exchange(self, ended: tuple[str, str] | None, final: bool = False) -> tuple[str, str] | None:
        """:meth:`exchange`; a rank that does not answer ends the run as failed, naming it."""
        try:
            return self.exchange(ended, final)
        except RuntimeError as err:  # a collective timed out or a peer's connection closed
            return "failed", self.lost(err)

    def _beat(self) -> None:
        key = f"distnav/beat/{self.info.rank}"
        store = self.store
        if store is None:  # (the heartbeat is started only with a store)
            return
        while not self._stopping.is_set():
            try:
                store.add(key, 1)
            except RuntimeError:  # DistStoreError, DistNetworkError: the store is gone with its machine
                return
            self._stopping.wait(HEARTBEAT_S)

    def close(self) -> None:
        """Stop the heartbeat before the process group (and its store) goes: a thread still inside the store's
        C++ client when it is destroyed aborts the process."""
        self._stopping.set()
        if self._heart is not None:
            self._heart.join(timeout=5)

    def silent_ranks(self) -> list[int] | None:
        """The ranks whose heartbeat stopped (watched for a few beats); None when the store cannot tell."""
        if self.store is None:
            return None
        try:
            keys = [f"distnav/beat/{r}" for r in range(self.info.world_size)]
            before = [self.store.add(k, 0) for k in keys]
            time.sleep(4 * HEARTBEAT_S)
            after = [self.store.add(k, 0) for k in keys]
        except RuntimeError:  # the store went with the rank that held it
            return None
        return [r for r, (a, b) in enumerate(zip(before, after)) if a == b]

    def exchange(self, ended: tuple[str, str] | None, final: bool = False) -> tuple[str, str] | None:
        """Synchronise; → (status, reason) of the run when some rank's part ended (``ended``: this rank's)."""
        start = time.perf_counter()
        code = torch.tensor([ENDINGS.index(ended[0]) if ended else 0], dtype=torch.int64)
        codes = [torch.zeros_like(code) for _ in range(self.info.world_size)]
        dist.all_gather(codes, code)
        self.params.synchronise()
        now = self.counters.flat()
        mine = [a - b for a, b in zip(now, self.known)]
        others = [t - m for t, m in zip(all_sum(mine), mine)]
        self.counters.add_flat(others)
        self.known = [a + b for a, b in zip(now, others)]
        self.share.renew(self.known[0])  # the run's frames at this synchronisation (flat() starts with them)
        rows, self.log.pending = self.log.pending, []
        gathered: list[Any] | None = [None] * self.info.world_size if self.info.is_main else None
        dist.gather_object(rows, gathered, dst=0)
        if gathered is not None:  # the main rank's
            for share in gathered[1:]:
                for row in share:
                    self.log.episode(row)
        self.seconds += time.perf_counter() - start
        self.count += 1
        worst = max(int(c) for c in codes)
        if worst == 0:
            return None
        if ended is not None and ENDINGS.index(ended[0]) == worst:
            return ended
        rank = next(r for r, c in enumerate(codes) if int(c) == worst)
        return ENDINGS[worst], f"rank {rank} stopped ({ENDINGS[worst]})"

    def digest(self) -> str:
        """A short hash of every parameter: equal on every rank after a synchronisation with the workers stopped."""
        return hashlib.sha256(self.params.flat().numpy().tobytes()).hexdigest()[:16]

    def lost(self, err: BaseException) -> str:
        """The failure line of a collective that raised (a rank died or its machine is gone), naming the ranks
        that stopped answering where the heartbeats tell."""
        self.connected = False
        silent = self.silent_ranks()
        if silent is None:
            who = "a rank, or the machine holding the rendezvous store, is gone"
        elif silent:
            who = f"rank {', '.join(map(str, silent))} failed (no heartbeat)"
        else:
            who = "every rank still beats: a collective timed out"
        detail = " ".join(str(err).split())  # gloo's message, on one line
        detail = detail.split(". ")[0][:160] if detail else type(err).__name__
        return f"rank {self.info.rank}: lost the other ranks in a synchronisation: {who} ({detail})"


HEARTBEAT_S = 0.5
"""Seconds between two heartbeats of a rank (a counter in torchrun's rendezvous store)."""
STORE_TIMEOUT_S = 10.0
"""How long a rank waits to reach the rendezvous store for its heartbeats (it is up: the process group formed)."""


def _rendezvous_store() -> "dist.Store | None":
    """A client of the store the ranks met at: torchrun exports its address (MASTER_ADDR, MASTER_PORT), and
    init_process_group joined it there too. None when it cannot be reached (the heartbeats are then off, and a
    lost rank is reported without its number)."""
    host, port = os.environ.get("MASTER_ADDR"), os.environ.get("MASTER_PORT")
    if not host or not port:
        return None
    try:
        return dist.TCPStore(host, int(port), is_master=False, timeout=datetime.timedelta(seconds=STORE_TIMEOUT_S))
    except (RuntimeError, ValueError):  # unreachable (DistStoreError, DistNetworkError), or a port not a number
        return None
