"""numba twins of the evaluation act: the eq. 17 features, the prior net and the actor's explore=False forward.

A platoon's decision in numpy_policy.py is ~60 numpy calls on arrays of a few hundred numbers, so its
cost is numpy's per-call overhead, not arithmetic; here each part is one compiled call over all envs and
agents. The features repeat FeatureBuilder's float64 operations in its order (no fastmath), so they are
bit for bit the numpy features; the nets sum their float32 products in their own order, so they equal the
numpy and torch forwards within float tolerance. tests/test_numpy_policy.py holds both to it. Importing
this module imports numba: numpy_policy decides whether to.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_JIT = dict(cache=True, nogil=True)
_FLOAT_MAX = np.finfo(np.float64).max
_MASKED = np.float32(-1e9)  # nets._MASKED


@numba.njit(**_JIT)
def _finite(x):
    """features.nan_to_num of one float64: NaN -> 0, ±inf -> ±max."""
    if math.isnan(x):
        return 0.0
    return min(max(x, -_FLOAT_MAX), _FLOAT_MAX)


@numba.njit(**_JIT)
def _clip(x, bound):
    """np.clip(x, -bound, bound) of one float64 (NaN stays NaN, as numpy's)."""
    if x < -bound:
        return -bound
    if x > bound:
        return bound
    return x


@numba.njit(**_JIT)
def features(speed, accel, last_command, radar_gap, radar_rel, position, held, age_ms, available, base_mps2,
             sender, receiver, valid, ahead, hop_feat, own_speed, with_delay, radar, has_base, agent_id,
             extrapolate_held, own_dim, nbr_dim, scales):
    """FeatureBuilder.__call__(obs, with_true=False) -> (own (E, A, own_dim) f32, nbr (E, A, K, nbr_dim) f32,
    mask (E, A, K) bool). Observation arrays as Observation holds them; base_mps2 (E, A) the residual's
    clipped base command (unread without has_base); the (A, K) tables FeatureBuilder's; scales (10,) the
    constants in the order features_scales gives them."""
    speed_scale, accel_max, spacing_scale, err_scale, clip_to = scales[0], scales[1], scales[2], scales[3], scales[4]
    standstill, headway, pair_m, max_age_s = scales[5], scales[6], scales[7], scales[8]
    n_envs, n_agents, n_cand = speed.shape[0], sender.shape[0], sender.shape[1]
    own = np.zeros((n_envs, n_agents, own_dim), np.float32)
    nbr = np.zeros((n_envs, n_agents, n_cand, nbr_dim), np.float32)
    mask = np.zeros((n_envs, n_agents, n_cand), np.bool_)
    for e in range(n_envs):
        for a in range(n_agents):
            i = a + 1
            v_i = speed[e, i]
            c = 0
            if own_speed:
                own[e, a, c] = _clip(v_i / speed_scale, clip_to)
                c += 1
            own[e, a, c] = _clip(accel[e, i] / accel_max, clip_to)
            c += 1
            if with_delay:
                own[e, a, c] = _clip(last_command[e, i] / accel_max, clip_to)
                c += 1
            if radar:
                own[e, a, c] = _clip((radar_gap[e, i] - (standstill + headway * v_i)) / spacing_scale, clip_to)
                own[e, a, c + 1] = _clip(radar_rel[e, i] / err_scale, clip_to)
                c += 2
            if has_base:
                own[e, a, c] = _clip(base_mps2[e, a] / accel_max, clip_to)
                c += 1
            if agent_id:
                own[e, a, c + a] = 1.0
            own_p = position[e, i]
            for k in range(n_cand):
                if not valid[a, k]:
                    continue  # padding: zero features, never usable
                s, r = sender[a, k], receiver[a, k]
                age = age_ms[e, s, r]
                fresh = available[e, s, r]
                usable = fresh if with_delay else not math.isnan(age)
                mask[e, a, k] = usable
                p_s = v_s = a_s = 0.0
                e_p = e_v = 0.0
                if usable:
                    p_s, v_s, a_s = _finite(held[e, s, r, 0]), _finite(held[e, s, r, 1]), _finite(held[e, s, r, 2])
                    if extrapolate_held:  # observe.extrapolate over the age (s)
                        t = _finite(age / 1000.0)
                        p_s = p_s + v_s * t + 0.5 * a_s * (t * t)
                        v_s = v_s + a_s * t
                        if v_s < 0.0:
                            v_s = 0.0
                    hops = float(abs(s - r))
                    if ahead[a, k]:
                        front, rear, rear_v = p_s, own_p, v_i
                        e_v = v_s - v_i
                    else:
                        front, rear, rear_v = own_p, p_s, v_s
                        e_v = v_i - v_s
                    e_p = front - rear - (hops * pair_m + headway * hops * rear_v)  # eq. 4
                nbr[e, a, k, 0] = _clip(e_p / spacing_scale, clip_to)
                nbr[e, a, k, 1] = _clip(e_v / err_scale, clip_to)
                nbr[e, a, k, 2] = _clip(a_s / accel_max, clip_to)
                nbr[e, a, k, 3] = _clip(hop_feat[a, k], clip_to)
                if with_delay:
                    age_s = _finite(age) / 1000.0 if fresh else max_age_s
                    nbr[e, a, k, 4] = _clip(age_s / max_age_s, clip_to)
                    nbr[e, a, k, 5] = 1.0 if fresh else 0.0
    return own, nbr, mask


@numba.njit(**_JIT)
def _affine(x, weight, bias, out):
    """out = x @ weight + bias for one row x (in,), weight (in, out) C-contiguous: row by row (axpy), which
    the compiler vectorises over the outputs without reordering any sum."""
    n_out = out.shape[0]
    for o in range(n_out):
        out[o] = bias[o]
    for i in range(x.shape[0]):
        xi = x[i]
        if xi != 0.0:
            for o in range(n_out):
                out[o] += xi * weight[i, o]


@numba.njit(**_JIT)
def _relu(x):
    for o in range(x.shape[0]):
        if x[o] < 0.0:
            x[o] = 0.0


@numba.njit(**_JIT)
def prior_logits(own, nbr, w_own, b_own, w_nbr, w_out, b_out):
    """PriorNet: b_i(o_i, j) logits (E, A, K) f32 from own (E, A, Fo), nbr (E, A, K, Fn); weights as (in, out)."""
    n_envs, n_agents, n_cand = nbr.shape[0], nbr.shape[1], nbr.shape[2]
    hidden = b_own.shape[0]
    logits = np.empty((n_envs, n_agents, n_cand), np.float32)
    q = np.empty(hidden, np.float32)
    h = np.empty(hidden, np.float32)
    for e in range(n_envs):
        for a in range(n_agents):
            _affine(own[e, a], w_own, b_own, q)
            for k in range(n_cand):
                _affine(nbr[e, a, k], w_nbr, q, h)
                _relu(h)
                total = b_out
                for o in range(hidden):
                    total += h[o] * w_out[o]
                logits[e, a, k] = total
    return logits


@numba.njit(**_JIT)
def gate_pre(own, nbr, w_q, b_q, w_k):
    """The multi-key gate's pre-activations W_q o_i + W_k x_j, (E, A, K, gate hidden) f32, before the tanh:
    numpy's vectorised tanh takes ~10 ns a value, a compiled libm tanh ~60 (numba has no SIMD tanh)."""
    n_envs, n_agents, n_cand = nbr.shape[0], nbr.shape[1], nbr.shape[2]
    groups, gate_dim = w_q.shape[0], b_q.shape[1]
    pre = np.empty((n_envs, n_agents, n_cand, gate_dim), np.float32)
    query = np.empty(gate_dim, np.float32)
    no_bias = np.zeros(gate_dim, np.float32)
    for e in range(n_envs):
        for a in range(n_agents):
            g = a if groups > 1 else 0
            _affine(own[e, a], w_q[g], b_q[g], query)
            for k in range(n_cand):
                out = pre[e, a, k]
                _affine(nbr[e, a, k], w_k[g], no_bias, out)
                for o in range(gate_dim):
                    out[o] += query[o]
    return pre


@numba.njit(**_JIT)
def actor(own, nbr, mask, gate_tanh, bias, has_bias, selection, has_selection, hop_weight, candidates, n_vehicles,
          tau, silence, w_own, b_own, w_msg, b_msg, w_v, b_v, w_mo, b_mo, w_trunk, b_trunk, w_head, b_head):
    """ActorNp.__call__ after the gate's tanh: (pre-squash head output (E, A) f32, selection (E, A, K) f32,
    adjacency (E, N, N) int8 [sender][receiver] as FeatureBuilder.adjacency). Weights (G, in, out), biases
    (G, out), G = 1 (shared actor) or A; gate_tanh (E, A, K, gate hidden) is tanh(gate_pre), unread with
    has_selection (the partners given)."""
    n_envs, n_agents, n_cand = nbr.shape[0], nbr.shape[1], nbr.shape[2]
    groups, hidden, msg_dim = w_own.shape[0], b_own.shape[1], b_msg.shape[1]
    n_keys = b_v.shape[1]
    head = np.empty((n_envs, n_agents), np.float32)
    chosen = np.zeros((n_envs, n_agents, n_cand), np.float32)
    adjacency = np.zeros((n_envs, n_vehicles, n_vehicles), np.int8)
    h_own = np.empty(hidden, np.float32)
    msg = np.empty((n_cand, msg_dim), np.float32)
    score = np.empty(n_keys, np.float32)
    logits = np.empty((n_keys, n_cand + 1), np.float32)
    weights = np.empty(n_cand, np.float32)
    summed = np.empty(msg_dim, np.float32)
    c = np.empty(msg_dim, np.float32)
    joined = np.empty(hidden + msg_dim, np.float32)
    trunk = np.empty(hidden, np.float32)
    out = np.empty(b_head.shape[1], np.float32)
    tau32 = np.float32(tau)
    for e in range(n_envs):
        for a in range(n_agents):
            g = a if groups > 1 else 0
            _affine(own[e, a], w_own[g], b_own[g], h_own)
            _relu(h_own)
            for k in range(n_cand):
                _affine(nbr[e, a, k], w_msg[g], b_msg[g], msg[k])
                _relu(msg[k])
            if has_selection:
                for k in range(n_cand):
                    chosen[e, a, k] = selection[e, a, k]
            else:  # score_kj = W_v tanh(...), then nets.gumbel_select with explore=False and eq. 27's max
                anyone = False
                for k in range(n_cand):
                    _affine(gate_tanh[e, a, k], w_v[g], b_v[g], score)
                    allowed = mask[e, a, k]
                    anyone = anyone or allowed
                    for j in range(n_keys):
                        x = score[j] + bias[e, a, k] if has_bias else score[j]
                        logits[j, k] = (x if tau32 == 1.0 else x / tau32) if allowed else _MASKED
                n_options = n_cand + 1 if silence else n_cand
                for j in range(n_keys):
                    logits[j, n_cand] = 0.0  # silence's "nobody": logit 0, always allowed
                    best = 0
                    for k in range(1, n_options):
                        if logits[j, k] > logits[j, best]:  # the first of equal maxima, as torch's argmax
                            best = k
                    if best < n_cand and (silence or anyone):
                        chosen[e, a, best] = 1.0
            total = np.float32(0.0)
            for k in range(n_cand):
                weights[k] = chosen[e, a, k] * hop_weight[a, k]  # eq. 26
                total += weights[k]
                if chosen[e, a, k] > 0.5 and candidates[a, k] >= 0:
                    adjacency[e, candidates[a, k], a + 1] = 1
            if not total > 0.0:
                total = np.float32(1.0)
            summed[:] = 0.0
            for k in range(n_cand):
                w = weights[k] / total
                if w != 0.0:
                    for o in range(msg_dim):
                        summed[o] += w * msg[k, o]
            _affine(summed, w_mo[g], b_mo[g], c)
            _relu(c)
            joined[:hidden] = h_own
            joined[hidden:] = c
            _affine(joined, w_trunk[g], b_trunk[g], trunk)
            _relu(trunk)
            _affine(trunk, w_head[g], b_head[g], out)
            head[e, a] = out[0]
    return head, chosen, adjacency


class CompiledFeatures:
    """FeatureBuilder(obs, with_true=False) as one `features` call: (own, nbr, mask, base_mps2), the
    arrays Features holds (the residual's base command stays the builder's Python controller)."""

    def __init__(self, builder):
        from dct.platoon import features as f

        p = builder.platoon
        self.builder = builder
        self.tables = (builder.sender, builder.receiver, builder.valid, builder.ahead, builder._hop_feat)
        self.flags = (builder.own_speed, builder.with_delay, builder.radar, builder.base is not None,
                      builder.agent_id, builder.extrapolate_held, builder.own_dim, builder.nbr_dim)
        self.scales = np.array([f.SPEED_SCALE_MPS, p.accel_max_mps2, f.SPACING_SCALE_M, f.SPEED_ERR_SCALE_MPS,
                                f.FEATURE_CLIP, p.standstill_m, p.headway_s, p.standstill_m + p.length_m,
                                builder.max_age_s], dtype=np.float64)
        self._no_base = np.zeros((1, 1))

    def __call__(self, obs):
        base = self.builder.base_command(obs)
        own, nbr, mask = features(
            obs.speed_mps, obs.accel_mps2, obs.last_command_mps2, obs.radar_gap_m, obs.radar_rel_speed_mps,
            obs.position_m, obs.held, obs.age_ms, obs.available, self._no_base if base is None else base,
            *self.tables, *self.flags, self.scales,
        )
        return own, nbr, mask, base


class CompiledActor:
    """ActorNp's forward as two kernel calls and numpy's tanh, on the torch actor's weights copied
    contiguous once."""

    def __init__(self, net, tau: float, hop_weight: np.ndarray, candidates: np.ndarray):
        def grab(layer):
            w = np.ascontiguousarray(layer.weight.detach().cpu().numpy(), dtype=np.float32)
            if layer.bias is None:
                return w, np.zeros(w.shape[::2], np.float32)
            return w, np.ascontiguousarray(layer.bias.detach().cpu().numpy(), dtype=np.float32)

        g = net.gate
        empty = np.zeros((0, 0, 0), np.float32), np.zeros((0, 0), np.float32)
        self.gate = (*grab(g.w_q), grab(g.w_k)[0]) if g else None
        w_v = grab(g.w_v) if g else empty
        self.weights = (*grab(net.own_enc), *grab(net.msg_enc), *w_v, *grab(net.msg_out), *grab(net.trunk),
                        *grab(net.head))
        self.hop_weight = np.ascontiguousarray(hop_weight, dtype=np.float32)
        self.candidates = np.ascontiguousarray(candidates, dtype=np.int64)
        self.n_vehicles = int(candidates.shape[0] + 1)
        self.tau, self.silence = float(tau), bool(net.silence)
        self.mid, self.half = 0.5 * (net.u_max + net.u_min), 0.5 * (net.u_max - net.u_min)
        self._none = np.zeros((1, 1, 1), np.float32)
        self._no_tanh = np.zeros((1, 1, 1, 1), np.float32)

    def act(self, own, nbr, mask, gate_bias=None, selection=None):
        """(command (E, A) f32, selection (E, A, K) f32, adjacency (E, N, N) int8)."""
        if selection is None:
            if self.gate is None:
                raise ValueError("an actor without a learned gate needs its partners given")
            gate_tanh = np.tanh(gate_pre(own, nbr, *self.gate))
        else:
            gate_tanh = self._no_tanh
        head, chosen, adjacency = actor(
            own, nbr, mask, gate_tanh, self._none if gate_bias is None else gate_bias, gate_bias is not None,
            self._none if selection is None else selection, selection is not None, self.hop_weight,
            self.candidates, self.n_vehicles, self.tau, self.silence, *self.weights,
        )
        # the deterministic squashing to [u_min, u_max] (tanh-Gaussian mean or deterministic head)
        return self.mid + self.half * np.tanh(head), chosen, adjacency

    def __call__(self, own, nbr, mask, gate_bias=None, selection=None):
        command, chosen, _ = self.act(own, nbr, mask, gate_bias, selection)
        return command, chosen
