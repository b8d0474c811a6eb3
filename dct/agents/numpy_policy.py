"""Torch-free deterministic acting for evaluation: the actor's and gate's explore=False forward in numpy.

Weights are copied out of the torch modules once, when `NumpyPolicy(learner)` is built; every
function here is the algebra of its torch counterpart in nets.py without autograd, sampling or the
dispatcher: one platoon's decision is ~40 numpy calls on (5 x 128)-sized arrays instead of ~300 torch
ops. The torch forward stays the reference (tests/test_numpy_policy.py holds the two equal); training
never calls this module.
"""

from __future__ import annotations

import numpy as np

_MASKED = np.float32(-1e9)  # nets._MASKED


def _array(t) -> np.ndarray:
    """A torch parameter or buffer as a float32 numpy copy (the module may keep training)."""
    return np.array(t.detach().cpu().numpy(), dtype=np.float32)


class GroupLinearNp:
    """nets.GroupLinear: x (G or 1, ..., in) -> (G, ..., out), one batched matmul (G = 1: a plain layer).

    Given several layers on the same input, their outputs side by side in one matmul (a layer without
    bias adds zeros): the same columns, fewer calls.
    """

    def __init__(self, *layers):
        self.weight = np.concatenate([_array(m.weight) for m in layers], axis=-1)  # (G, in, out)
        biases = [np.zeros(m.weight.shape[::2], np.float32) if m.bias is None else _array(m.bias) for m in layers]
        self.bias = None if all(m.bias is None for m in layers) else np.concatenate(biases, axis=-1)[:, None, :]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        lead = x.shape[1:-1]
        out = np.matmul(x.reshape(x.shape[0], -1, x.shape[-1]), self.weight)
        if self.bias is not None:
            out += self.bias
        return out.reshape(out.shape[0], *lead, out.shape[-1])


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0, out=x)


def logsigmoid(x: np.ndarray) -> np.ndarray:
    """log σ(x) = -log(1 + e^-x), finite for every float32 x (F.logsigmoid)."""
    return np.negative(np.logaddexp(np.float32(0.0), -x))


def sigmoid(x: np.ndarray) -> np.ndarray:
    """σ(x) without overflow for large |x| (torch.sigmoid)."""
    e = np.exp(-np.abs(x))
    return np.where(x >= 0, 1.0, e) / (1.0 + e)


class PriorNp:
    """nets.PriorNet: b_i(o_i, j) logits (B, A, K) from own (B, A, Fo) and nbr (B, A, K, Fn).

    compiled: one numba call (numba_policy.prior_logits) instead of the numpy layers, equal within float
    tolerance."""

    def __init__(self, prior, compiled: bool = False):
        self.w_own, self.b_own = np.ascontiguousarray(_array(prior.fc_own.weight).T), _array(prior.fc_own.bias)
        self.w_nbr = np.ascontiguousarray(_array(prior.fc_nbr.weight).T)
        self.w_out, self.b_out = _array(prior.fc_out.weight)[0], _array(prior.fc_out.bias)[0]
        self._compiled = None
        if compiled:
            from dct.agents.numba_policy import prior_logits

            self._compiled = prior_logits

    def __call__(self, own: np.ndarray, nbr: np.ndarray) -> np.ndarray:
        if self._compiled is not None:
            return self._compiled(own, nbr, self.w_own, self.b_own, self.w_nbr, self.w_out, self.b_out)
        hidden = nbr @ self.w_nbr
        hidden += (own @ self.w_own + self.b_own)[..., None, :]
        return _relu(hidden) @ self.w_out + self.b_out


def gate_select(logits: np.ndarray, mask: np.ndarray, tau: float, silence: bool) -> np.ndarray:
    """nets.gumbel_select with explore=False, then eq. 27's max over the keys: logits (..., keys, K),
    mask (..., K) bool -> selection (..., K) in {0, 1} (float32)."""
    k = logits.shape[-1]
    allowed = mask[..., None, :]
    if silence:  # the candidate "nobody": logit 0, always allowed
        logits = np.concatenate([logits, np.zeros((*logits.shape[:-1], 1), logits.dtype)], axis=-1)
        allowed = np.concatenate([np.broadcast_to(allowed, (*mask.shape[:-1], 1, k)),
                                  np.ones((*mask.shape[:-1], 1, 1), bool)], axis=-1)
    y = np.where(allowed, logits if tau == 1.0 else logits / np.float32(tau), _MASKED)  # x / 1 is x
    # one-hot of each key's argmax (the first of equal maxima, as torch), then the max over keys
    picked = (y.argmax(axis=-1)[..., None] == np.arange(y.shape[-1])).any(axis=-2)
    if silence:
        return picked[..., :k].astype(np.float32)
    return (picked & mask.any(axis=-1, keepdims=True)).astype(np.float32)


def distance_weights(selection: np.ndarray, hop_weight: np.ndarray) -> np.ndarray:
    """nets.distance_weights (eq. 26): ω over the selected set, zero elsewhere."""
    w = selection * hop_weight
    total = w.sum(axis=-1, keepdims=True)
    return w / np.where(total > 0, total, np.float32(1.0))


class ActorNp:
    """nets.Actor's explore=False forward: (command (B, A), selection (B, A, K)), both float32.

    Inputs as the torch actor's: own (B, A, Fo), nbr (B, A, K, Fn), mask (B, A, K) bool; hop_weight
    (A, K) is eq. 26's numerators (the learner's); `selection` fixes the partners (no gate), `gate_bias`
    is added to every key's logits.
    """

    def __init__(self, actor, tau: float, hop_weight: np.ndarray, compiled: bool = False,
                 candidates: np.ndarray | None = None):
        self._compiled = None
        if compiled:  # numba kernels (numba_policy.actor): equal within float tolerance
            from dct.agents.numba_policy import CompiledActor

            table = np.full(np.shape(hop_weight), -1) if candidates is None else candidates  # (A, K) senders
            self._compiled = CompiledActor(actor, tau, hop_weight, table)
        self.groups, self.stochastic, self.silence, self.tau = actor.groups, actor.stochastic, actor.silence, tau
        self.mid, self.half = 0.5 * (actor.u_max + actor.u_min), 0.5 * (actor.u_max - actor.u_min)
        g = actor.gate
        self.gate = g is not None
        # the layers reading own features (encoder, gate query) and candidates' (encoder, gate key): one matmul each
        self.own_in = GroupLinearNp(actor.own_enc, *([g.w_q] if g else []))
        self.nbr_in = GroupLinearNp(actor.msg_enc, *([g.w_k] if g else []))
        self.hidden, self.msg_dim = actor.own_enc.weight.shape[-1], actor.msg_enc.weight.shape[-1]
        self.w_v = GroupLinearNp(g.w_v) if g else None
        self.msg_out, self.trunk, self.head = (GroupLinearNp(m) for m in (actor.msg_out, actor.trunk, actor.head))
        self.hop_weight = np.asarray(hop_weight, dtype=np.float32)
        self._hop: dict[int, np.ndarray] = {}  # hop weights in the grouped layout, per batch size

    def _in(self, x: np.ndarray) -> np.ndarray:
        b, a = x.shape[:2]
        return x.reshape(1, b * a, *x.shape[2:]) if self.groups == 1 else np.swapaxes(x, 0, 1)

    def _out(self, y: np.ndarray, b: int, a: int) -> np.ndarray:
        return y.reshape(b, a, *y.shape[2:]) if self.groups == 1 else np.swapaxes(y, 0, 1)

    def __call__(
        self, own: np.ndarray, nbr: np.ndarray, mask: np.ndarray, gate_bias: np.ndarray | None = None, selection: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        if self._compiled is not None:
            return self._compiled(own, nbr, mask, gate_bias, selection)
        b, a = own.shape[:2]
        h, h2 = self.hidden, self.msg_dim
        own_h, nbr_h = self.own_in(self._in(own)), self.nbr_in(self._in(nbr))
        h_own = _relu(own_h[..., :h])  # (G, M, H)
        msg = _relu(nbr_h[..., :h2])  # (G, M, K, H/2)
        if selection is None:
            # MultiKeyGate: score_kj = W_v tanh(W_q o_i + W_k x_j), logits (G, M, keys, K)
            pre = nbr_h[..., h2:]
            pre += own_h[..., None, h:]
            logits = np.swapaxes(self.w_v(np.tanh(pre, out=pre)), -1, -2)
            if gate_bias is not None:
                logits = logits + self._in(gate_bias)[..., None, :]
            sel = gate_select(logits, self._in(mask), self.tau, self.silence)
        else:
            sel = self._in(selection)
        hop = self._hop.get(b)
        if hop is None:
            hop = self._hop[b] = self._in(np.broadcast_to(self.hop_weight, (b, *self.hop_weight.shape))).copy()
        omega = distance_weights(sel, hop)
        c = _relu(self.msg_out(np.matmul(omega[..., None, :], msg)[..., 0, :]))  # Σ_k ω_k msg_k
        out = self.head(_relu(self.trunk(np.concatenate([h_own, c], axis=-1))))
        out = self._out(out, b, a)
        # tanh-Gaussian mean (eps = 0) or the deterministic head: the same squashing to [u_min, u_max]
        return self.mid + self.half * np.tanh(out[..., 0]), self._out(sel, b, a)


class NumpyPolicy:
    """A learner's deterministic act (backbone.act with explore=False) in numpy: (commands (E, A) m/s²
    float64, adjacency (E, N, N) int8). The weights are the learner's when this is built.

    compiled (default: where numba imports, default_compiled) runs the features, the prior net and the
    actor as numba kernels (numba_policy.py): a few calls per decision instead of ~60 numpy calls. False
    keeps the numpy layers, the reference the kernels are tested against.
    """

    def __init__(self, learner, compiled: bool | None = None):
        self.features = learner.features
        if compiled is None:
            compiled = default_compiled(learner.recipe)
        self.compiled = compiled
        f = self.features
        self.actor = ActorNp(learner.actor, learner.gumbel_tau, f.hop_weight, compiled, f.candidates)
        self.gate = learner.numpy_gate(compiled)  # the method's gate_inputs in numpy, None: the learned gate alone
        self._features = None
        if compiled:
            from dct.agents.numba_policy import CompiledFeatures

            self._features = CompiledFeatures(self.features)

    def __call__(self, obs) -> tuple[np.ndarray, np.ndarray]:
        if self._features is not None:  # compiled: the kernels also give the adjacency
            own, nbr, mask, base_mps2 = self._features(obs)
            bias, selection = (None, None) if self.gate is None else self.gate(own, nbr, mask)
            command, _, adjacency = self.actor._compiled.act(own, nbr, mask, bias, selection)
        else:
            f = self.features(obs, with_true=False)
            own, nbr, mask, base_mps2 = f.own, f.nbr, f.mask, f.base_mps2
            bias, selection = (None, None) if self.gate is None else self.gate(own, nbr, mask)
            command, selection = self.actor(own, nbr, mask, bias, selection)
            adjacency = self.features.adjacency(selection > 0.5)
        command = command.astype(np.float64)
        if base_mps2 is not None:  # a residual policy corrects its base controller's command
            command += base_mps2
        return command, adjacency


def default_compiled(recipe) -> bool:
    """Whether the numpy act runs compiled: wherever numba imports. Not tied to sim.kernel, which promises the
    same environment numbers under numpy and numba; the compiled act equals the layers within float
    tolerance only, so tying it to the kernel would make the kernel change a policy's metrics."""
    from dct.channel.kernel import numba_importable

    return numba_importable()
