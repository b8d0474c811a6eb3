"""Networks: grouped layers, tanh-Gaussian head, multi-key gate (eq. 25-27), prior net, attention critic."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
_MASKED = -1e9  # finite, so a row with nothing allowed stays NaN-free


class GroupLinear(nn.Module):
    """G independent linear layers applied in one batched matmul: x (G or 1, ..., in) -> (G, ..., out).

    G = 1 is an ordinary (shared) layer; G = agents gives per-agent actors, G = 2 the twin critics.
    """

    def __init__(self, groups: int, n_in: int, n_out: int, bias: bool = True):
        super().__init__()
        self.groups = groups
        bound = 1.0 / math.sqrt(n_in)
        self.weight = nn.Parameter(torch.empty(groups, n_in, n_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(groups, n_out).uniform_(-bound, bound)) if bias else None

    def forward(self, x: torch.Tensor, only: int | None = None) -> torch.Tensor:
        weight = self.weight if only is None else self.weight[only : only + 1]
        bias = None if self.bias is None else self.bias if only is None else self.bias[only : only + 1]
        return _affine(x, weight, None if bias is None else bias.unsqueeze(1))

    def split_in(self, x: torch.Tensor, lo: int, hi: int, acc: torch.Tensor | None = None) -> torch.Tensor:
        """The share of input features lo:hi, x (G or 1, ..., hi - lo): x W[lo:hi] + acc, acc the other
        features' share (G, ..., out); where acc is None, x W[lo:hi] + the bias. forward(cat([x1, x2])) equals
        split_in(x2, n1, n, split_in(x1, 0, n1)) up to float summation order, and a share that several passes
        have in common is computed once."""
        weight = self.weight[:, lo:hi]
        if acc is not None:
            acc = acc.reshape(acc.shape[0], -1, acc.shape[-1])
        elif self.bias is not None:
            acc = self.bias.unsqueeze(1)
        return _affine(x, weight, acc)


def _affine(x: torch.Tensor, weight: torch.Tensor, acc: torch.Tensor | None) -> torch.Tensor:
    """x (G or 1, ..., in) @ weight (G, in, out) [+ acc, broadcast to (G, M, out)] -> (G, ..., out)."""
    g = weight.shape[0]
    lead = x.shape[1:-1]
    flat = x.reshape(x.shape[0], -1, x.shape[-1])
    if flat.shape[0] != g:
        flat = flat.expand(g, -1, -1)
    out = torch.bmm(flat, weight) if acc is None else torch.baddbmm(acc, flat, weight)
    return out.reshape(g, *lead, weight.shape[-1])


def small_softmax(x: torch.Tensor) -> torch.Tensor:
    """Softmax over a short last axis (a handful of agents or candidates): several times faster on CPU
    than torch.softmax, whose kernel is tuned for long rows."""
    e = (x - x.detach().amax(dim=-1, keepdim=True)).exp()
    return e / e.sum(dim=-1, keepdim=True)


# --------------------------------------------------------------------------- gate (eq. 25-27)
def _with_silence(logits: torch.Tensor, allowed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Append the candidate "nobody" to every key: logit 0, always allowed (W_v's bias sets the threshold)."""
    return (torch.cat([logits, logits.new_zeros(*logits.shape[:-1], 1)], dim=-1),
            torch.cat([allowed, allowed.new_ones(*allowed.shape[:-1], 1)], dim=-1))


def gate_entropy(logits: torch.Tensor, mask: torch.Tensor, silence: bool) -> torch.Tensor:
    """H(ρ(A | s)) of the keys, nats: logits (..., keys, K), mask (..., K) -> (...), summed over the keys.

    The hard Gumbel sample of a key is distributed as the softmax of its masked logits (Gumbel-max), so
    this is the exact entropy of each key's choice (τ shapes only the backward pass)."""
    allowed = mask.unsqueeze(-2).expand_as(logits)
    if silence:
        logits, allowed = _with_silence(logits, allowed)
    logp = torch.log_softmax(logits.masked_fill(~allowed, _MASKED), dim=-1)
    return -(logp.exp() * logp).masked_fill(~allowed, 0.0).sum(dim=(-1, -2))


def gumbel_select(
    logits: torch.Tensor, mask: torch.Tensor, tau: float, explore: bool,
    generator: torch.Generator | None = None, silence: bool = False,
) -> torch.Tensor:
    """Straight-through hard Gumbel-softmax per key over the allowed candidates.

    logits (..., keys, K), mask (..., K) bool -> (..., keys, K): each key a one-hot in the forward pass
    (the soft sample's gradient in the backward pass); a key with no allowed candidate selects nothing.
    silence: every key may also choose nobody (the paper's "communicate or not", eq. 25).
    explore=False takes the argmax of the logits (no noise).
    """
    allowed = mask.unsqueeze(-2).expand_as(logits)
    if silence:
        logits, allowed = _with_silence(logits, allowed)
    y = logits
    if explore:
        u = torch.rand(logits.shape, generator=generator, dtype=logits.dtype).clamp_(1e-10, 1.0 - 1e-7)
        y = y - torch.log(-torch.log(u))
    y = (y / tau).masked_fill(~allowed, _MASKED)
    picks = F.one_hot(y.argmax(dim=-1), y.shape[-1]).to(y.dtype)
    if torch.is_grad_enabled():  # without autograd the soft term is exactly zero: skip it
        soft = small_softmax(y)
        picks = picks + (soft - soft.detach())  # exactly the one-hot forward, the soft gradient backward
    if silence:
        return picks[..., :-1]
    return picks * allowed.any(dim=-1, keepdim=True)


def adjacency_from_keys(keys: torch.Tensor) -> torch.Tensor:
    """Eq. 27: A_ij = max over the m keys, (..., keys, K) -> (..., K)."""
    return keys.max(dim=-2).values


def distance_weights(selection: torch.Tensor, hop_weight: torch.Tensor) -> torch.Tensor:
    """Eq. 26: ω_j = 2^-|i-j| / Σ_{l selected} 2^-|i-l| over the selected set (zero elsewhere)."""
    w = selection * hop_weight
    total = w.sum(dim=-1, keepdim=True)
    # nobody selected (a silent agent): divide by 1, not by ~0, so the straight-through gradient stays finite
    return w / torch.where(total > 0, total, torch.ones_like(total))


class MultiKeyGate(nn.Module):
    """Eq. 25 read per candidate: score_kj = W_v tanh(W_q o_i + W_k x_j), one row of W_v per key.

    o_i are the agent's own features (the query), x_j candidate j's received features (the key): a
    one-hidden-layer scorer of every (agent, candidate) pair, cheap enough to run per candidate.
    """

    def __init__(self, groups: int, own_dim: int, nbr_dim: int, gate_hidden: int, keys: int):
        super().__init__()
        self.w_q = GroupLinear(groups, own_dim, gate_hidden)
        self.w_k = GroupLinear(groups, nbr_dim, gate_hidden, bias=False)
        self.w_v = GroupLinear(groups, gate_hidden, keys)

    def forward(self, own: torch.Tensor, nbr: torch.Tensor) -> torch.Tensor:
        """own (G, M, F_own), nbr (G, M, K, F_nbr) -> logits (G, M, keys, K)."""
        score = self.w_v(torch.tanh(self.w_q(own).unsqueeze(-2) + self.w_k(nbr)))
        return score.transpose(-1, -2)


# --------------------------------------------------------------------------- actor
def tanh_gaussian(
    mean: torch.Tensor, log_std: torch.Tensor, low: float, high: float, explore: bool,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Reparameterised sample scaled to [low, high] and its log-density (tanh and scale corrected)."""
    log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
    std = log_std.exp()
    eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype) if explore else torch.zeros_like(mean)
    z = mean + std * eps
    half = 0.5 * (high - low)
    u = 0.5 * (high + low) + half * torch.tanh(z)
    # log(1 - tanh(z)^2) in a form that stays finite for large |z|
    log_det = 2.0 * (math.log(2.0) - z - F.softplus(-2.0 * z)) + math.log(half)
    log_prob = -0.5 * eps**2 - log_std - 0.5 * math.log(2 * math.pi) - log_det
    return u, log_prob


@dataclass
class ActorOut:
    action: torch.Tensor  # (B, A) command, m/s^2
    log_prob: torch.Tensor | None  # (B, A); None for a deterministic actor
    selection: torch.Tensor  # (B, A, K) partners used (straight-through values)
    gate_entropy: torch.Tensor | None = None  # (B, A) H(ρ) of the keys, nats (actors built with silence)


@dataclass
class ActorCode:
    """Actor.encode's result, in the actor's group layout (G, M = B·A or B, ...)."""

    b: int
    a: int
    h_own: torch.Tensor  # (G, M, H) own encoding
    trunk_own: torch.Tensor  # (G, M, H) the trunk's pre-activation share of h_own, its bias included
    msg: torch.Tensor  # (G, M, K, H/2) every candidate's message encoding
    mask: torch.Tensor  # (G, M, K) bool
    logits: torch.Tensor | None  # (G, M, keys, K) the gate's, prior bias added; None without the gate


class Actor(nn.Module):
    """π(u | c_i, o_i): own encoder, message encoder, optional multi-key gate, distance-weighted message
    aggregate e_i, and a tanh-Gaussian (or deterministic tanh) head scaled to [u_min, u_max].

    Inputs are (B, A, ...) per agent; with groups = A every agent has its own weights.
    """

    def __init__(
        self, own_dim: int, nbr_dim: int, hidden: int, groups: int, keys: int, u_min: float, u_max: float,
        *, gate: bool = True, stochastic: bool = True, silence: bool = False,
    ):
        super().__init__()
        self.groups, self.u_min, self.u_max, self.stochastic = groups, u_min, u_max, stochastic
        self.silence = silence  # dct's gate: keys may choose nobody, and the gate reports H(ρ)
        self.own_enc = GroupLinear(groups, own_dim, hidden)
        msg_dim = hidden // 2  # per-candidate encodings are K times as many rows: keep them narrow
        self.msg_enc = GroupLinear(groups, nbr_dim, msg_dim)
        self.gate = MultiKeyGate(groups, own_dim, nbr_dim, hidden // 2, keys) if gate else None
        self.msg_out = GroupLinear(groups, msg_dim, msg_dim)  # e_i: encodes the weighted messages into c_i
        self.trunk = GroupLinear(groups, hidden + msg_dim, hidden)
        self.head = GroupLinear(groups, hidden, 2 if stochastic else 1)

    def _in(self, x: torch.Tensor) -> torch.Tensor:
        b, a = x.shape[:2]
        return x.reshape(1, b * a, *x.shape[2:]) if self.groups == 1 else x.transpose(0, 1)

    def _out(self, y: torch.Tensor, b: int, a: int) -> torch.Tensor:
        return y.reshape(b, a, *y.shape[2:]) if self.groups == 1 else y.transpose(0, 1)

    def forward(
        self, own: torch.Tensor, nbr: torch.Tensor, mask: torch.Tensor, hop_weight: torch.Tensor, *,
        explore: bool, tau: float = 1.0, generator: torch.Generator | None = None,
        gate_bias: torch.Tensor | None = None, selection: torch.Tensor | None = None, entropy: bool = True,
    ) -> ActorOut:
        """own (B, A, Fo), nbr (B, A, K, Fn), mask (B, A, K) bool, hop_weight (A, K).

        selection (B, A, K) fixes the partners (no gate); otherwise the gate picks them, with
        gate_bias (B, A, K) (the prior's log-score) added to every key's logits. entropy=False skips H(ρ).
        """
        code = self.encode(own, nbr, mask, gate_bias, gated=selection is None)
        return self.decide(code, hop_weight, explore=explore, tau=tau, generator=generator, selection=selection,
                           entropy=entropy)

    def encode(
        self, own: torch.Tensor, nbr: torch.Tensor, mask: torch.Tensor, gate_bias: torch.Tensor | None = None,
        gated: bool = True,
    ) -> ActorCode:
        """The part of `forward` that draws no noise: the encodings and (gated) the gate's logits. Every pass
        over the same inputs and weights, sampled or not, shares it (`decide` on one code)."""
        b, a = own.shape[:2]
        own_g, nbr_g = self._in(own), self._in(nbr)
        h_own = F.relu(self.own_enc(own_g))  # (G, M, H)
        msg = F.relu(self.msg_enc(nbr_g))  # (G, M, K, H/2)
        logits = None
        if gated:
            logits = self.gate(own_g, nbr_g)
            if gate_bias is not None:
                logits = logits + self._in(gate_bias).unsqueeze(-2)
        return ActorCode(b, a, h_own, self.trunk.split_in(h_own, 0, h_own.shape[-1]), msg, self._in(mask), logits)

    def decide(
        self, code: ActorCode, hop_weight: torch.Tensor, *, explore: bool, tau: float = 1.0,
        generator: torch.Generator | None = None, selection: torch.Tensor | None = None, entropy: bool = True,
    ) -> ActorOut:
        """`forward` from a code of `encode`: the gate's sample (or the fixed selection), e_i and the head."""
        b, a, logits = code.b, code.a, code.logits
        gate_h = None
        if selection is None:
            keys = gumbel_select(logits, code.mask, tau, explore, generator, silence=self.silence)
            sel = adjacency_from_keys(keys)
            if self.silence and entropy:
                gate_h = self._out(gate_entropy(logits, code.mask, silence=True), b, a)
        else:
            sel = self._in(selection)
        omega = distance_weights(sel, self._in(hop_weight.expand(b, a, -1)))
        c = F.relu(self.msg_out((omega.unsqueeze(-1) * code.msg).sum(dim=-2)))
        # trunk(cat[h_own, c]) as h_own's share (in the code) + c's: the sampled and deterministic passes over
        # the same inputs differ in c only
        hidden = code.h_own.shape[-1]
        out = self.head(F.relu(self.trunk.split_in(c, hidden, hidden + c.shape[-1], code.trunk_own)))
        out = self._out(out, b, a)
        selection_out = self._out(sel, b, a)
        if self.stochastic:
            u, logp = tanh_gaussian(out[..., 0], out[..., 1], self.u_min, self.u_max, explore, generator)
            return ActorOut(u, logp, selection_out, gate_h)
        mid, half = 0.5 * (self.u_max + self.u_min), 0.5 * (self.u_max - self.u_min)
        return ActorOut(mid + half * torch.tanh(out[..., 0]), None, selection_out, gate_h)


# --------------------------------------------------------------------------- prior net
class PriorNet(nn.Module):
    """b_i(o_i, j): two FC layers on (own features, candidate j's features incl. its hop) -> logit.

    The first layer on the concatenation is computed as W_o o_i + W_n x_j, so o_i's part is done once
    per agent instead of once per candidate.
    """

    def __init__(self, own_dim: int, nbr_dim: int, hidden: int):
        super().__init__()
        self.fc_own = nn.Linear(own_dim, hidden)
        self.fc_nbr = nn.Linear(nbr_dim, hidden, bias=False)
        self.fc_out = nn.Linear(hidden, 1)

    def forward(self, own: torch.Tensor, nbr: torch.Tensor) -> torch.Tensor:
        """own (B, A, Fo), nbr (B, A, K, Fn) -> logits (B, A, K)."""
        if torch.is_grad_enabled():
            hidden = F.relu(self.fc_own(own).unsqueeze(-2) + self.fc_nbr(nbr))
        else:  # the gate's bias: in place, one (B, A, K, H) tensor instead of three
            hidden = self.fc_nbr(nbr).add_(self.fc_own(own).unsqueeze(-2)).relu_()
        return self.fc_out(hidden).squeeze(-1)


# --------------------------------------------------------------------------- critics
class AttentionCritic(nn.Module):
    """Twin MAAC-style centralised critics, Q_i(s, u) for every agent i at once.

    One encoder layer gives agent k's state encoding s_k = ReLU(W o_k) and its (o, a) encoding
    e_k = ReLU(W o_k + w_a u_k). Agent i's s_i queries the others' e_k (multi-head attention, i
    excluded); the head maps [e_i, attended values] -> hidden -> Q_i. Three FC layers from (o_i, u_i)
    to Q_i, with the action at the input so that Q can bend in u differently in every state.
    """

    def __init__(self, obs_dim: int, hidden: int, action_scale: float, heads: int = 2, twins: int = 2):
        super().__init__()
        attend = hidden // 4  # five agents need no wide attention; it is a third of the critic's cost
        if attend % heads:
            raise ValueError("hidden / 4 must be a multiple of the attention heads")
        g, self.heads, self.twins = twins, heads, twins
        self.action_scale = action_scale  # actions enter the nets as u / scale, O(1)
        self.enc = GroupLinear(g, obs_dim, hidden)
        self.enc_act = nn.Parameter(torch.empty(g, hidden).uniform_(-1.0, 1.0))
        self.query = GroupLinear(g, hidden, attend, bias=False)
        self.key = GroupLinear(g, hidden, attend, bias=False)
        self.value = GroupLinear(g, hidden, attend)
        self.head_e = GroupLinear(g, hidden, hidden)
        self.head_x = GroupLinear(g, attend, hidden, bias=False)
        self.out = GroupLinear(g, hidden, 1)

    def _split(self, x: torch.Tensor) -> torch.Tensor:
        return x.reshape(*x.shape[:-1], self.heads, x.shape[-1] // self.heads)

    def _attend(self, s: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
        """s, e (G, B, A, H) -> for every i the attention over the others' values (G, B, A, H/4)."""
        g, b, a, _ = s.shape
        if a == 1:  # a single agent has nobody to attend to
            return s.new_zeros(g, b, a, self.key.weight.shape[-1])
        q, k = self._split(self.query(s)), self._split(self.key(e))
        v = self._split(F.leaky_relu(self.value(e)))
        logits = torch.einsum("gbihd,gbjhd->gbhij", q, k) / math.sqrt(q.shape[-1])
        logits = logits.masked_fill(torch.eye(a, dtype=torch.bool), float("-inf"))
        return torch.einsum("gbhij,gbjhd->gbihd", small_softmax(logits), v).flatten(-2)

    def forward(self, obs: torch.Tensor, u_self: torch.Tensor, u_others: torch.Tensor | None = None) -> torch.Tensor:
        """obs (B, A, F), u_self (B, A) the action in agent i's own Q_i, u_others (B, A) the actions agent
        i's attention sees of the others (default u_self) -> Q (twins, B, A)."""
        pre = self.enc(obs.unsqueeze(0))  # (G, B, A, H)
        w_a = self.enc_act[:, None, None]
        e_self = F.relu(pre + (u_self / self.action_scale).unsqueeze(-1).unsqueeze(0) * w_a)
        if u_others is None:
            e_others = e_self
        else:
            e_others = F.relu(pre + (u_others / self.action_scale).unsqueeze(-1).unsqueeze(0) * w_a)
        att = self._attend(F.relu(pre), e_others)
        return self.out(F.relu(self.head_e(e_self) + self.head_x(att))).squeeze(-1)

    @torch.no_grad()
    def pairwise(
        self, obs: torch.Tensor, u_base: torch.Tensor, u_samples: torch.Tensor, grid: torch.Tensor, twin: int = 0
    ) -> torch.Tensor:
        """Q_i with u_i on a grid and u_j = sample s, everyone else at u_base, for every pair (i, j).

        obs (B, A, F), u_base (B, A), u_samples (S, B, A), grid (G,) -> (S, B, A_i, A_j, G) of one twin.
        (The j == i entries are meaningless.) u_i enters Q_i only through e_i, u_j only through j's key
        and value, so the sweep costs one head layer per (pair, sample, grid point), not a critic pass.
        """
        t, c = twin, self.action_scale
        u_base, u_samples, grid = u_base / c, u_samples / c, grid / c
        pre = self.enc(obs.unsqueeze(0), t)[0]  # (B, A, H)
        s = F.relu(pre)
        w_a = self.enc_act[t]
        e_base = F.relu(pre + u_base.unsqueeze(-1) * w_a)  # (B, A, H)
        e_samp = F.relu(pre.unsqueeze(0) + u_samples.unsqueeze(-1) * w_a)  # (S, B, A, H)
        e_grid = F.relu(pre.unsqueeze(-2) + grid[:, None] * w_a)  # (B, A, G, H)
        a = obs.shape[1]
        q = self._split(self.query(s.unsqueeze(0), t)[0])  # (B, A, h, d)
        k_b = self._split(self.key(e_base.unsqueeze(0), t)[0])
        v_b = self._split(F.leaky_relu(self.value(e_base.unsqueeze(0), t)[0]))
        k_s = self._split(self.key(e_samp.unsqueeze(0), t)[0])  # (S, B, A, h, d)
        v_s = self._split(F.leaky_relu(self.value(e_samp.unsqueeze(0), t)[0]))
        scale = math.sqrt(q.shape[-1])
        l_base = torch.einsum("bihd,bkhd->bhik", q, k_b) / scale  # (B, h, A_i, A_k)
        l_samp = torch.einsum("bihd,sbjhd->sbhij", q, k_s) / scale  # (S, B, h, A_i, A_j)
        eye = torch.eye(a, dtype=torch.bool)
        # for pair (i, j): column k = j takes the sample's logit, the others the base logits
        logits = torch.where(eye, l_samp.unsqueeze(-1), l_base.unsqueeze(0).unsqueeze(-2))  # (S,B,h,Ai,Aj,Ak)
        logits = logits.masked_fill(eye[:, None, :], float("-inf"))  # i never attends to itself
        weights = small_softmax(logits)
        values = torch.where(
            eye[:, :, None, None], v_s.unsqueeze(2), v_b.unsqueeze(0).unsqueeze(2)
        )  # (S, B, A_j, A_k, h, d)
        att = torch.einsum("sbhijk,sbjkhd->sbijhd", weights, values).flatten(-2)  # (S, B, A_i, A_j, d_att)
        from_x = self.head_x(att.unsqueeze(0), t)[0]  # (S, B, A_i, A_j, H)
        from_e = self.head_e(e_grid.unsqueeze(0), t)[0]  # (B, A_i, G, H)
        # memory-bound: one (sample, grid point) block at a time, in one reused buffer that stays in cache
        w_out, b_out = self.out.weight[t][:, 0], self.out.bias[t][0]
        q = from_x.new_empty(grid.shape[0], *from_x.shape[:-1])  # (G, S, B, A_i, A_j)
        block = torch.empty_like(from_x[0])
        for k in range(grid.shape[0]):
            e_k = from_e[:, :, k].unsqueeze(-2)
            for s_ in range(from_x.shape[0]):
                torch.add(from_x[s_], e_k, out=block).relu_()
                torch.matmul(block, w_out, out=q[k, s_])
        return (q + b_out).permute(1, 2, 3, 4, 0).contiguous()  # (S, B, A_i, A_j, G)


class IndependentCritic(nn.Module):
    """Twin Q_i(o_i, u_i) of independent learners (D3PG): three FC layers, nothing of other agents' actions."""

    def __init__(self, obs_dim: int, hidden: int, action_scale: float, twins: int = 2):
        super().__init__()
        self.action_scale = action_scale
        self.fc1 = GroupLinear(twins, obs_dim + 1, hidden)
        self.fc2 = GroupLinear(twins, hidden, hidden)
        self.fc3 = GroupLinear(twins, hidden, 1)

    def forward(self, obs: torch.Tensor, u_self: torch.Tensor, u_others: torch.Tensor | None = None) -> torch.Tensor:
        """obs (B, A, F), u_self (B, A) -> Q (twins, B, A); u_others is ignored by construction."""
        x = torch.cat([obs, (u_self / self.action_scale).unsqueeze(-1)], dim=-1).unsqueeze(0)
        return self.fc3(F.relu(self.fc2(F.relu(self.fc1(x))))).squeeze(-1)


def polyak(target: nn.Module, online: nn.Module, beta: float) -> None:
    """target <- beta * online + (1 - beta) * target, in place."""
    targets, onlines = list(target.parameters()), list(online.parameters())
    if len(targets) != len(onlines):
        raise ValueError("polyak: the target and the online net differ in their parameters")
    with torch.no_grad():
        torch._foreach_lerp_(targets, onlines, beta)  # one multi-tensor call: the per-tensor lerp_'s numbers
