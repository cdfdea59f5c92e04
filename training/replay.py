"""Device-resident replay for off-policy learners: a ring of whole world-episodes and
proportional prioritised sampling over the agents' transitions in it (Schaul et al. 2016).

Frames (observations, actions, rewards) are stored once per world and slot; a transition
is an item (episode slot c, time t, agent a) that points into them, so the next state of a
decision spanning several slots costs no extra storage. Everything is a torch tensor on
the env's device; inserting and sampling never read a value back to the host.
"""

from __future__ import annotations

import math

import torch


class SumTree:
    """A binary sum tree over ``size`` non-negative leaves, flat in one tensor (root at 1,
    leaves at ``cap .. 2 cap - 1``). Updates and searches are vectorised over a batch:
    one gather/scatter per tree level, no Python loop over items.

    Shapes: ``update(idx (M,), value (M,))``; ``find(u (M,)) -> (M,)`` leaf indices.
    """

    def __init__(self, size: int, device: torch.device | str = "cpu"):
        if size < 1:
            raise ValueError(f"SumTree: size must be >= 1, got {size}")
        self.size = size
        self.depth = max(0, math.ceil(math.log2(size)))
        self.cap = 1 << self.depth
        # float64 keeps the partial sums exact enough for millions of leaves.
        self.tree = torch.zeros(2 * self.cap, dtype=torch.float64, device=device)

    def total(self) -> torch.Tensor:
        """Sum of all leaves, a 0-d tensor (stays on the device)."""
        return self.tree[1]

    def leaves(self, idx: torch.Tensor) -> torch.Tensor:
        return self.tree[idx + self.cap]

    def update(self, idx: torch.Tensor, value: torch.Tensor) -> None:
        """Set leaves ``idx`` to ``value`` and refresh their ancestors. Repeated indices
        are allowed: each parent is recomputed from its children, so duplicates write the
        same number."""
        pos = idx.long() + self.cap
        self.tree[pos] = value.to(self.tree.dtype)
        for _ in range(self.depth):
            pos = pos // 2
            self.tree[pos] = self.tree[2 * pos] + self.tree[2 * pos + 1]

    def find(self, u: torch.Tensor) -> torch.Tensor:
        """The leaf whose prefix-sum interval holds each ``u`` in [0, total). A branch
        whose sum is zero is never entered, so zero-priority leaves are never returned
        (while the total is positive) even where rounding puts ``u`` at an edge."""
        u = u.to(self.tree.dtype).clone()
        pos = torch.ones_like(u, dtype=torch.long)
        for _ in range(self.depth):
            left = self.tree[2 * pos]
            right = self.tree[2 * pos + 1]
            go_right = ((u >= left) | (left <= 0)) & (right > 0)
            u = torch.where(go_right, u - left, u)
            pos = 2 * pos + go_right.long()
        return pos - self.cap


class PrioritizedSampler:
    """Proportional prioritised replay over ``size`` items.

    P(i) = p_i^alpha / sum_k p_k^alpha with p_i = |delta_i| + eps; a new item enters with
    the largest priority seen so far, so it is replayed at least once soon; an item that
    is not a transition (an agent that did not decide) has priority 0 and is never drawn.
    Importance weights w_i = (n P(i))^-beta / max_batch w (n: items held), normalised by
    the batch maximum.

    Args:
        size: number of items. alpha: priority exponent. eps: added to |delta|.
    """

    def __init__(self, size: int, alpha: float, eps: float, device: torch.device | str = "cpu"):
        self.tree = SumTree(size, device)
        self.alpha, self.eps = alpha, eps
        self.max_priority = torch.ones((), dtype=torch.float64, device=device)
        self.count = torch.zeros((), dtype=torch.float64, device=device)

    def insert(self, idx: torch.Tensor, valid: torch.Tensor) -> None:
        """(Re)fill items ``idx`` (M,): valid ones at the maximum priority, the others at 0.
        ``idx`` must not repeat."""
        valid = valid.to(torch.float64)
        old = (self.tree.leaves(idx) > 0).to(torch.float64)
        self.count += valid.sum() - old.sum()
        self.tree.update(idx, valid * self.max_priority ** self.alpha)

    def sample(self, batch: int, beta: float) -> tuple[torch.Tensor, torch.Tensor]:
        """Draw ``batch`` items by priority, stratified over [0, total) (one uniform draw
        per equal segment). Returns indices (batch,) long and weights (batch,) float32.
        The caller checks that some item has positive priority."""
        total = self.tree.total()
        dev = self.tree.tree.device
        u = (torch.arange(batch, device=dev, dtype=torch.float64)
             + torch.rand(batch, device=dev, dtype=torch.float64)) / batch * total
        idx = self.tree.find(u)
        prob = self.tree.leaves(idx) / total
        w = (self.count * prob).pow(-beta)
        return idx, (w / w.max()).float()

    def update(self, idx: torch.Tensor, td_error: torch.Tensor) -> None:
        """New priorities |td_error| + eps for items ``idx`` (they must be valid items)."""
        p = td_error.detach().abs().to(torch.float64) + self.eps
        self.max_priority = torch.maximum(self.max_priority, p.max())
        self.tree.update(idx, p ** self.alpha)

    def state_dict(self) -> dict:
        return {"tree": self.tree.tree, "max_priority": self.max_priority, "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        self.tree.tree.copy_(state["tree"])
        self.max_priority.copy_(state["max_priority"])
        self.count.copy_(state["count"])


class EpisodeReplay:
    """A ring of ``capacity`` world-episodes of ``slots`` slots each.

    ``spec`` maps a field name to (per-slot shape, dtype); field k is stored as a tensor
    (capacity, slots, *shape). :meth:`claim` hands out the ring rows the next episodes go
    to (the oldest first); the learner writes them with ``frames[k][rows, t] = x``.

    Args:
        capacity: world-episodes held. slots: T. spec: the fields. device: where they live.
    """

    def __init__(self, capacity: int, slots: int, spec: dict[str, tuple[tuple[int, ...], torch.dtype]],
                 device: torch.device | str = "cpu"):
        self.capacity, self.slots, self.device = capacity, slots, torch.device(device)
        self.frames = {k: torch.zeros((capacity, slots, *shape), dtype=dtype, device=self.device)
                       for k, (shape, dtype) in spec.items()}
        self.ptr = 0
        self.filled = 0

    def claim(self, n: int) -> torch.Tensor:
        """Rows (n,) long for the next n episodes; n must not exceed the capacity."""
        if n > self.capacity:
            raise ValueError(f"EpisodeReplay: {n} episodes at once exceed the capacity "
                             f"{self.capacity}")
        rows = (self.ptr + torch.arange(n, device=self.device)) % self.capacity
        self.ptr = (self.ptr + n) % self.capacity
        self.filled = min(self.capacity, self.filled + n)
        return rows

    def item_index(self, rows: torch.Tensor, agents: int) -> torch.Tensor:
        """Item numbers (n, T, agents) of every (row, slot, agent) of ``rows``: items are
        numbered (row * T + t) * agents + a."""
        t = torch.arange(self.slots, device=self.device)
        a = torch.arange(agents, device=self.device)
        return (rows.view(-1, 1, 1) * self.slots + t.view(1, -1, 1)) * agents + a.view(1, 1, -1)

    def decode(self, idx: torch.Tensor, agents: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Item numbers (M,) -> row, slot, agent, each (M,) long."""
        a = idx % agents
        rt = idx // agents
        return rt // self.slots, rt % self.slots, a

    def state_dict(self) -> dict:
        return {"frames": self.frames, "ptr": self.ptr, "filled": self.filled}

    def load_state_dict(self, state: dict) -> None:
        for k, v in state["frames"].items():
            self.frames[k].copy_(v)
        self.ptr, self.filled = int(state["ptr"]), int(state["filled"])


def semi_mdp_targets(rewards: torch.Tensor, acted: torch.Tensor, gamma: float
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Semi-MDP transitions of one whole episode per row.

    A decision at slot t lasts until the agent's next decision t' (or the episode's end
    T, which is terminal). Its return is R_t = sum_{k=t}^{t'-1} gamma^(k-t) r_k, and it
    bootstraps from slot t' with discount gamma^(t'-t) (0 at the end). Rewards an agent
    receives while it does not decide belong to its latest decision.

    Shapes: rewards, acted (n, T, A) -> ret (n, T, A) float, next (n, T, A) long in
    (t, T], disc (n, T, A) float; meaningful where ``acted``.
    """
    n, T, A = rewards.shape
    dev = rewards.device
    ret = torch.zeros_like(rewards)
    nxt = torch.zeros(n, T, A, dtype=torch.long, device=dev)
    acc = torch.zeros(n, A, dtype=rewards.dtype, device=dev)
    nxt_slot = torch.full((n, A), T, dtype=torch.long, device=dev)
    for t in range(T - 1, -1, -1):
        r_t = rewards[:, t] + gamma * acc
        ret[:, t] = r_t
        nxt[:, t] = nxt_slot
        m = acted[:, t]
        acc = torch.where(m, torch.zeros_like(acc), r_t)
        nxt_slot = torch.where(m, torch.full_like(nxt_slot, t), nxt_slot)
    steps = (nxt - torch.arange(T, device=dev).view(1, T, 1)).to(rewards.dtype)
    disc = torch.where(nxt < T, gamma ** steps, torch.zeros_like(steps))
    return ret, nxt, disc
