"""The learned estimators: the seed's two networks, a GRU, a KalmanNet-style hybrid and a learned linear filter.

Every network maps the measurement stream ``z(0), z(1), ...`` of one episode to one output per
step: the state estimate ``x_hat(k|k) = [q, q']`` on Estimate ids, or the h-step prediction
``z_hat(k+h|k)`` of the position on Predict ids; the GRU also forecasts, on Forecast ids, the
Gaussian ``N(m_l, s_l^2)`` of ``q(k+l)`` for every lead ``l = 0 .. L``. They share one recurrent interface:

* ``state_dim`` and :meth:`initial_state` -- the recurrent state is one float tensor
  ``(n, state_dim)`` that is all zeros at the start of an episode (what ``predict`` resets to);
* :meth:`forward` ``(z (B, T, 1), state (B, state_dim)) -> (y (B, T, out_dim), state)`` runs a
  sequence (training, truncated BPTT carries the returned state);
* :meth:`step` ``(z (n, 1), state) -> (y (n, out_dim), state)`` is one step (``predict``).

Inputs and outputs are in physical units; each network normalises internally with fixed
per-channel scales (``z_scale``, ``y_scale``, buffers stored in the checkpoint): ``z~ = z / s_z``,
``y = s_y * y~``. Scale-only normalisation (the signals are zero-mean) keeps the all-zero start
state equal to the prior mean ``x(0) ~ N(0, I)``.

Seed = *Neural network application to ship position estimation* (Section III, Simulations I and II).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from agents.config import ARCHITECTURES
from ship_gym.errors import UserInputError
from ship_gym.forecast import LOG_STD_BOUNDS


class _Scaled(nn.Module):
    """Holds the fixed normalisation scales ``z_scale (1,)`` and ``y_scale (scale_dim,)``
    (``scale_dim = out_dim``, or 1 for a forecast head: the one scale of the position)."""

    lead_steps = 0

    def __init__(self, out_dim: int, z_scale=1.0, y_scale=None, scale_dim: int | None = None):
        super().__init__()
        self.out_dim = int(out_dim)
        n_scale = self.out_dim if scale_dim is None else int(scale_dim)
        self.register_buffer("z_scale", torch.as_tensor(np.atleast_1d(z_scale), dtype=torch.float32).reshape(1))
        ys = np.ones(n_scale) if y_scale is None else np.atleast_1d(y_scale)
        if ys.size != n_scale:
            raise UserInputError(f"y_scale must hold {n_scale} scale(s), got {ys.size}")
        self.register_buffer("y_scale", torch.as_tensor(ys, dtype=torch.float32).reshape(n_scale))

    def initial_state(self, n: int) -> torch.Tensor:
        return torch.zeros(n, self.state_dim)

    def step(self, z: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        y, state = self.forward(z[:, None, :], state)
        return y[:, 0], state


class PaperRMLP(_Scaled):
    """Seed Simulation I: the recurrent multilayer network (a Jordan network).

    Two inputs, the current measurement and the previous network output (its position
    component), two tanh hidden layers of 10 and 10, two linear outputs, the state estimate:

        y(k) = W3 tanh(W2 tanh(W1 [z~(k), y~_q(k-1)] + b1) + b2) + b3,   y(-1) = 0.

    Trained by :func:`agents.training.train_paper` with plain back-propagation (SGD, lr 0.005,
    momentum 0.2) on 150 pairs ``(z(k), x(k))`` against the true states.
    """

    arch = "paper-rmlp"
    state_dim = 2

    def __init__(self, out_dim: int = 2, z_scale=1.0, y_scale=None, hidden: tuple[int, ...] = (10, 10)):
        super().__init__(out_dim, z_scale, y_scale)
        self.hidden = tuple(hidden)
        self.mlp = _mlp(2, self.hidden, out_dim)

    def forward(self, z, state):
        zn = z / self.z_scale
        prev = state
        outs = []
        for k in range(zn.shape[1]):
            prev = self.mlp(torch.cat([zn[:, k], prev[:, :1]], dim=-1))
            outs.append(prev)
        return torch.stack(outs, dim=1) * self.y_scale, prev

    def forward_feedback(self, z: torch.Tensor, feedback: torch.Tensor) -> torch.Tensor:
        """The whole training record at once, the fed-back output given (normalised, (B, T, 1))."""
        return self.mlp(torch.cat([z / self.z_scale, feedback], dim=-1))


class PaperTDL(_Scaled):
    """Seed Simulation II: the tapped-delay-line network (the predictor).

    Five inputs, the current and the four previous measurements, three tanh hidden layers of
    10-10-10, one linear output, the predicted measurement ``z_hat(k+h|k)``:

        z_hat(k+h) = MLP([z~(k), z~(k-1), ..., z~(k-4)]),   z(j < 0) = 0.

    The recurrent state is the delay line ``[z~(k-1), ..., z~(k-4)]``. Trained on measurements
    only (lr 0.001, momentum 0.1): the network never sees the true states.
    """

    arch = "paper-tdl"

    def __init__(self, out_dim: int = 1, z_scale=1.0, y_scale=None, taps: int = 5, hidden: tuple[int, ...] = (10, 10, 10)):
        super().__init__(out_dim, z_scale, y_scale)
        self.taps = int(taps)
        self.hidden = tuple(hidden)
        self.mlp = _mlp(self.taps, self.hidden, out_dim)

    @property
    def state_dim(self) -> int:
        return self.taps - 1

    def windows(self, z: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """``(B, T, taps)``: row k holds ``[z~(k), z~(k-1), ..., z~(k-taps+1)]``."""
        zn = (z / self.z_scale)[..., 0]
        line = torch.cat([state.flip(-1), zn], dim=1)  # oldest first
        win = line.unfold(1, self.taps, 1)  # (B, T, taps), oldest first
        return win.flip(-1)

    def forward(self, z, state):
        win = self.windows(z, state)
        return self.mlp(win) * self.y_scale, win[:, -1, :-1]


class GRUEstimator(_Scaled):
    """A GRU estimator/predictor with learned sinusoidal time features.

    Input per step: the normalised measurement and ``n_time`` pairs ``sin(w_j t), cos(w_j t)``
    of the time since the episode start ``t = k dt`` at learnable frequencies ``w_j``
    (Time2Vec, Kazemi et al. 2019) initialised on the grid ``w_j = j w_max / n_time`` (spacing
    0.083 rad/s by default, so every frequency below w_max lies within half a spacing, inside the
    main lobe ``2 pi / (200 dt) = 0.063 rad/s`` of a 200-step episode, of a grid frequency). A sea that is
    the same every episode (the paper sea) can so be learned from data together with its phase;
    on random seas the features carry nothing and the GRU tracks the sea from the data:

        u(k) = [z~(k), sin(w t_k), cos(w t_k)],   h(k) = GRU(u(k), h(k-1)),   h(-1) = 0,
        y(k) = s_y * (W_o [h(k), u(k)] + b_o).

    With ``lead_steps = L > 0`` (the Forecast ids) the head is probabilistic: ``out_dim = 2 (L + 1)``
    outputs, the Gaussian forecast ``N(m_l, s_l^2)`` of ``q(k + l)`` for every lead ``l = 0 .. L``
    (:func:`forecast_head`), learned in units of the position scale ``s_q = y_scale (1,)``.

    State: ``[k, h (layers * hidden)]``.
    """

    arch = "gru"

    def __init__(self, out_dim: int, z_scale=1.0, y_scale=None, hidden: int = 64, layers: int = 1,
                 n_time: int = 24, w_max: float = 2.0, dt: float = 0.5, lead_steps: int = 0):
        self.lead_steps = int(lead_steps)
        if self.lead_steps and out_dim != 2 * (self.lead_steps + 1):
            raise UserInputError(f"a forecast head for {self.lead_steps} leads has out_dim {2 * (self.lead_steps + 1)}, "
                                 f"got {out_dim}")
        super().__init__(out_dim, z_scale, y_scale, scale_dim=1 if self.lead_steps else None)
        self.hidden, self.layers, self.n_time, self.dt = int(hidden), int(layers), int(n_time), float(dt)
        self.time_freq = nn.Parameter(torch.linspace(w_max / max(self.n_time, 1), w_max, self.n_time))
        in_dim = 1 + 2 * self.n_time
        self.gru = nn.GRU(in_dim, self.hidden, self.layers, batch_first=True)
        self.head = nn.Linear(self.hidden + in_dim, out_dim)

    @property
    def state_dim(self) -> int:
        return 1 + self.layers * self.hidden

    def forward(self, z, state):
        B, T, _ = z.shape
        k0 = state[:, :1]
        h0 = state[:, 1:].reshape(B, self.layers, self.hidden).transpose(0, 1).contiguous()
        t = (k0 + torch.arange(T, dtype=z.dtype)) * self.dt  # (B, T)
        arg = t[..., None] * self.time_freq
        u = torch.cat([z / self.z_scale, torch.sin(arg), torch.cos(arg)], dim=-1)
        h, hT = self.gru(u, h0)
        y = self.head(torch.cat([h, u], dim=-1))
        y = forecast_head(y, self.y_scale) if self.lead_steps else y * self.y_scale
        new_state = torch.cat([k0 + T, hT.transpose(0, 1).reshape(B, -1)], dim=-1)
        return y, new_state


class _ShipWaves(_Scaled):
    """The predict step shared by :class:`KalmanNet` and :class:`LinearFilter`: the exact discrete
    ship model (a, b, c, dt of the id) augmented with a harmonic exosystem of ``n_waves``
    oscillators whose frequencies ``w_j`` (initialised on a grid ``w_min .. w_max``) and initial
    wave states ``m_w`` are learned -- the filter knows the ship, not the sea:

        x(k|k-1) = F(w) x(k-1|k-1),   x(-1|-1) = [0, 0, m_w],

    ``F(w) = expm(A(w) dt)`` the exact discretisation of the ship of seed eq. (6) driven by
    ``sum_j s_j`` through ``1/a``, each ``(s_j, c_j)`` a harmonic oscillator ``s' = w_j c``,
    ``c' = -w_j s``, differentiable in ``w``. ``x_scale (dim_x,)`` is the fixed scale of the state:
    the gains are learned in normalised units and soft-bounded by ``g = gain_bound``,
    ``K = s_x / s_z * g tanh(K~ / g)`` (:meth:`physical_gain`).
    """

    def __init__(self, out_dim: int, z_scale=1.0, y_scale=None, ship=(1.0, 0.06, 0.36), dt: float = 0.5,
                 horizon: int = 0, n_waves: int = 8, w_min: float = 0.2, w_max: float = 2.0, x_scale=None,
                 gain_bound: float = 2.0):
        super().__init__(out_dim, z_scale, y_scale)
        self.gain_bound = float(gain_bound)
        self.ship = tuple(float(v) for v in ship)
        self.dt, self.horizon, self.n_waves = float(dt), int(horizon), int(n_waves)
        self.dim_x = 2 + 2 * self.n_waves
        self.wave_freq = nn.Parameter(torch.linspace(w_min, w_max, self.n_waves, dtype=torch.float64))
        self.wave_m0 = nn.Parameter(torch.zeros(2 * self.n_waves, dtype=torch.float64))
        xs = np.ones(self.dim_x) if x_scale is None else np.asarray(x_scale, dtype=float)
        self.register_buffer("x_scale", torch.as_tensor(xs, dtype=torch.float32).reshape(self.dim_x))

    def transition(self) -> torch.Tensor:
        """``F(w)`` (dim_x, dim_x), differentiable in the learned frequencies (float64).

        Exact discretisation: ``F = expm(A dt)`` of the augmented continuous system."""
        a, b, c = self.ship
        n = self.dim_x
        A = torch.zeros(n, n, dtype=torch.float64)
        A[0, 1] = 1.0
        A[1, 0] = -c / a
        A[1, 1] = -b / a
        s = 2 + 2 * torch.arange(self.n_waves)
        A[1, s] = 1.0 / a
        A = A.index_put((s, s + 1), self.wave_freq.abs())
        A = A.index_put((s + 1, s), -self.wave_freq.abs())
        return torch.linalg.matrix_exp(A * self.dt)

    def _transitions(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``(F, F^h or None)`` in float32."""
        F = self.transition()
        # F^h before F.float(): backward sums F's gradients in the reverse order of their making
        Fh = torch.linalg.matrix_power(F, self.horizon).float() if self.horizon else None
        return F.float(), Fh

    def _prior_mean(self) -> torch.Tensor:
        """``x(-1|-1) = [0, 0, m_w]`` float32."""
        return torch.cat([torch.zeros(2, dtype=torch.float64), self.wave_m0]).float()

    def physical_gain(self, normalised: torch.Tensor) -> torch.Tensor:
        """``K = s_x / s_z * g tanh(K~ / g)``: a normalised gain ``K~ (..., dim_x)`` in physical units."""
        return self.gain_bound * torch.tanh(normalised / self.gain_bound) * self.x_scale / self.z_scale


class KalmanNet(_ShipWaves):
    """KalmanNet-style hybrid (Revach et al., IEEE TSP 2022): model-based predict, learned gain.

    The predict step is :class:`_ShipWaves`' (the ship exact, the sea's oscillators learned):

        x(k|k-1) = F(w) x(k-1|k-1),   x(-1|-1) = [0, 0, m_w],
        x(k|k)   = x(k|k-1) + K(k) (z(k) - H x(k|k-1)),
        K(k)     = s_x / s_z * g tanh(FC(GRU(FC(c tanh(f(k) / c)))) / g),

    with the four normalised difference features of KalmanNet: observation difference
    ``z(k) - z(k-1)``, innovation ``z(k) - H x(k|k-1)``, forward-evolution difference
    ``x(k-1|k-1) - x(k-2|k-2)`` and forward-update difference ``x(k-1|k-1) - x(k-1|k-2)``,
    each divided by its scale and soft-clipped at ``c = feature_clip`` (5); the normalised gain is
    soft-bounded by ``g = gain_bound`` (2): both keep a filter that goes unstable during training
    from feeding exploding features back into its own gain (off when 0 / large).
    The learned frequencies and initial state converge on the paper sea to its one sea; on random
    seas they form an assumed frequency grid and the GRU gain tracks the episode's sea through the
    wave states.
    The output is ``[q, q'](k|k)`` or ``H F(w)^h x(k|k)`` (Predict ids). With ``output_adapt = b > 0``
    (Predict ids) the prediction row also follows the GRU state,

        z_hat(k+h|k) = H F(w)^h x(k|k) + s_z * sum_i (x_i(k|k) / s_x,i) * b tanh(FC_p(h(k))_i / b),

    so that the extrapolation over the horizon can follow the episode's sea where the fixed
    oscillator grid cannot (``FC_p`` starts at zero: the plain output).

    State: ``[k, x(k|k), x(k-1|k-1) - x(k-1|k-2), x(k|k) - x(k-1|k-1), z(k), h]`` minus the prior
    (so that all zeros is the episode start). ``predict`` runs :meth:`inference_step`, the same step
    with the trained constants folded in.
    """

    arch = "kalmannet"

    def __init__(self, out_dim: int, z_scale=1.0, y_scale=None, ship=(1.0, 0.06, 0.36), dt: float = 0.5,
                 horizon: int = 0, n_waves: int = 8, w_min: float = 0.2, w_max: float = 2.0,
                 hidden: int = 64, x_scale=None, gain_bound: float = 2.0, feature_clip: float = 5.0,
                 output_adapt: float = 0.0):
        super().__init__(out_dim, z_scale, y_scale, ship, dt, horizon, n_waves, w_min, w_max, x_scale, gain_bound)
        self.feature_clip = float(feature_clip)
        self.output_adapt = float(output_adapt)
        if self.output_adapt and not self.horizon:
            raise UserInputError("output_adapt corrects the prediction row: it needs a Predict id (horizon > 0)")
        self.hidden = int(hidden)
        n_feat = 2 + 2 * self.dim_x
        self.fc_in = nn.Sequential(nn.Linear(n_feat, 2 * hidden), nn.ReLU())
        self.gru = nn.GRUCell(2 * hidden, hidden)
        self.fc_out = nn.Sequential(nn.Linear(hidden, 2 * hidden), nn.ReLU(), nn.Linear(2 * hidden, self.dim_x))
        nn.init.zeros_(self.fc_out[-1].weight)
        nn.init.zeros_(self.fc_out[-1].bias)
        if self.output_adapt:
            self.fc_pred = nn.Linear(hidden, self.dim_x)
            nn.init.zeros_(self.fc_pred.weight)
            nn.init.zeros_(self.fc_pred.bias)

    @property
    def state_dim(self) -> int:
        return 1 + 3 * self.dim_x + 1 + self.hidden

    def forward(self, z, state):
        T = z.shape[1]
        F32, Fh = self._transitions()
        m0, d = self._prior_mean(), self.dim_x
        # upd_prev = x(k-1|k-1) - x(k-1|k-2), evo_prev = x(k-1|k-1) - x(k-2|k-2)
        k0, x_post, upd_prev, evo_prev, z_prev, h = state.split([1, d, d, d, 1, self.hidden], dim=1)
        x_post = x_post + m0
        first = (k0 == 0).float()
        outs = []
        for k in range(T):
            zk = z[:, k]
            x_prior = x_post @ F32.T
            innov = zk - x_prior[:, :1]
            obs_diff = (zk - z_prev) * (1 - first)
            feat = torch.cat([obs_diff / self.z_scale, innov / self.z_scale,
                              evo_prev / self.x_scale, upd_prev / self.x_scale], dim=-1)
            if self.feature_clip > 0:
                feat = self.feature_clip * torch.tanh(feat / self.feature_clip)
            h = self.gru(self.fc_in(feat), h)
            gain = self.physical_gain(self.fc_out(h))
            x_new = x_prior + gain * innov
            upd_prev = x_new - x_prior
            evo_prev = (x_new - x_post) * (1 - first)
            x_post, z_prev, first = x_new, zk, torch.zeros_like(first)
            y = x_post[:, :self.out_dim] if Fh is None else x_post @ Fh[:1].T
            if self.output_adapt:  # a Predict id (checked at construction)
                b = self.output_adapt
                y = y + self.z_scale * (x_post / self.x_scale * (b * torch.tanh(self.fc_pred(h) / b))).sum(-1, keepdim=True)
            outs.append(y)
        new_state = torch.cat([k0 + T, x_post - m0, upd_prev, evo_prev, z_prev, h], dim=-1)
        return torch.stack(outs, dim=1), new_state

    def inference_arrays(self) -> dict:
        """The trained network with its constants folded for :meth:`inference_step` (float32
        tensors, computed in float64; ``predict`` reads them again only when a weight changes).

        The step runs feature-major: every quantity is ``(features, n_envs)``, so that the state's
        blocks are contiguous rows, a layer is ``W u + b`` with ``W (out, in)`` and ``b (out, 1)``.
        Every ``tanh`` is written ``b tanh(u / b) = 2b sigmoid(2u / b) - b`` (torch's float32
        sigmoid costs a third of its tanh here) and the affine parts are folded into the layers
        next to them, with ``x~ = x - x(-1|-1)`` the state the recurrent state stores:

        * prediction: ``x~(k|k-1) = F x~ + (F m - m)``, ``m = x(-1|-1)``;
        * features: ``FC_in(c tanh(f / c)) = (2c W) sigmoid(2 f / c) + (b - c W 1)``, the feature
          scales inside ``2 / c`` (``c = 0``: ``FC_in(f)``), ``W``'s columns in the
          order the state stores the differences;
        * GRU (torch's ``GRUCell``: ``r, z = sigmoid(W_r,z u + U_r,z h + b_r,z)``,
          ``n = tanh(W_n u + b_in + r (U_n h + b_hn))``, ``h' = n + z (h - n)``): one
          ``(3H, .)`` product of the input, rows ``[r, z, 2 W_n u]``, and one of ``h``, rows
          ``[r, z, 2 U_n h]``, so that ``n = 2 sigmoid(2 W_n u + r 2 U_n h) - 1``;
        * gain: ``K e = (2 g s sigmoid(2 FC(h) / g) - g s) e``, ``s = s_x / s_z``, ``2 / g`` in FC;
        * output: ``H F^h x = r . x~ + r . m`` with ``r = H F^h``; with ``output_adapt = b``
          the correction ``s_z sum_i x_i / s_x,i b tanh(p_i / b)`` is
          ``sum_i x_i w2_i sigmoid(2 p_i / b) - w . x``, ``w = s_z b / s_x``, ``w2 = 2w``,
          the last term folded into ``r``.

        Equal to :meth:`forward` up to float32 rounding (tested to 1e-5)."""
        dd = torch.float64
        H, d = self.hidden, self.dim_x

        def col(v):  # a bias, broadcast over the envs
            return v.reshape(-1, 1)

        with torch.no_grad():
            F = self.transition()
            m = self._prior_mean().to(dd)
            sz = self.z_scale.to(dd)
            sx = self.x_scale.to(dd)
            inv = torch.cat([1 / sz, 1 / sz, 1 / sx, 1 / sx])  # order of the features
            W1, b1 = self.fc_in[0].weight.to(dd), self.fc_in[0].bias.to(dd)
            c = self.feature_clip
            if c > 0:
                feat_scale, W1f, b1f = 2 * inv / c, 2 * c * W1, b1 - c * W1.sum(1)
            else:
                feat_scale, W1f, b1f = inv, W1, b1
            # the state stores [upd, evo], the features are [evo, upd]: reorder W's columns
            W1f = W1f[:, torch.cat([torch.arange(2), torch.arange(2 + d, 2 + 2 * d), torch.arange(2, 2 + d)])]
            Wi, Wh = self.gru.weight_ih.to(dd), self.gru.weight_hh.to(dd)
            bi, bh = self.gru.bias_ih.to(dd), self.gru.bias_hh.to(dd)
            Wgu, Wgh = torch.cat([Wi[:2 * H], 2 * Wi[2 * H:]]), torch.cat([Wh[:2 * H], 2 * Wh[2 * H:]])
            bgu = torch.cat([bi[:2 * H] + bh[:2 * H], 2 * bi[2 * H:]])
            bgh = torch.cat([torch.zeros(2 * H, dtype=dd), 2 * bh[2 * H:]])
            g = self.gain_bound
            gs = g * sx / sz
            a = {"F": F, "prior_bias": col(F @ m - m), "feat_scale": col(feat_scale), "W1": W1f, "b1": col(b1f),
                 "Wgu": Wgu, "bgu": col(bgu), "Wgh": Wgh, "bgh": col(bgh), "minus_one": torch.tensor(-1.0, dtype=dd),
                 "W2": self.fc_out[0].weight.to(dd), "b2": col(self.fc_out[0].bias.to(dd)),
                 "W3": (2 / g) * self.fc_out[2].weight.to(dd), "b3": col((2 / g) * self.fc_out[2].bias.to(dd)),
                 "gain2": col(2 * gs), "minus_gain1": col(-gs)}
            if self.horizon:
                r = torch.linalg.matrix_power(F, self.horizon)[0]
                if self.output_adapt:
                    bo = self.output_adapt
                    w = sz * bo / sx
                    a.update(Wp=(2 / bo) * self.fc_pred.weight.to(dd), bp=col((2 / bo) * self.fc_pred.bias.to(dd)),
                             w2=col(2 * w), m_w2=col(2 * w * m))
                    r = r - w
                a.update(out_row=r[None, :], out_bias=(m @ r).reshape(1, 1))
            return {k: v.to(torch.float32).contiguous() for k, v in a.items()}

    def inference_step(self, z: np.ndarray, state: np.ndarray, arrays: dict) -> tuple[np.ndarray, np.ndarray]:
        """One step of :meth:`forward` on numpy float32 ``z (n, 1)``, ``state (n, state_dim)`` with
        :meth:`inference_arrays`' ``arrays``: ``(y (n, out_dim), new state)``, what ``predict``
        runs. It computes feature-major and returns the state as the transpose of a contiguous
        ``(state_dim, n)`` array (Fortran order), which it reads again without a copy; a state in
        any other layout is copied once."""
        A = arrays
        d, H = self.dim_x, self.hidden
        with torch.no_grad():
            z = torch.from_numpy(np.ascontiguousarray(z.T))  # (1, n)
            s = torch.from_numpy(np.ascontiguousarray(state.T))  # (state_dim, n)
            k, x, h = s[:1], s[1:1 + d], s[2 + 3 * d:]
            first = k == 0
            x_new = torch.addmm(A["prior_bias"], A["F"], x)  # x~(k|k-1) until the update below
            innov = z - x_new[:1]
            obs_diff = (z - s[1 + 3 * d:2 + 3 * d]).masked_fill_(first, 0.0)
            feat = torch.cat([obs_diff, innov, s[1 + d:1 + 3 * d]]).mul_(A["feat_scale"])
            if self.feature_clip > 0:
                feat.sigmoid_()
            u = torch.addmm(A["b1"], A["W1"], feat).relu_()
            gu, gh = torch.addmm(A["bgu"], A["Wgu"], u), torch.addmm(A["bgh"], A["Wgh"], h)
            rz = gu[:2 * H].add_(gh[:2 * H]).sigmoid_()
            cand = torch.add(A["minus_one"], torch.addcmul(gu[2 * H:], rz[:H], gh[2 * H:]).sigmoid_(), alpha=2)
            h_new = torch.addcmul(cand, rz[H:], h - cand)
            o = torch.addmm(A["b2"], A["W2"], h_new).relu_()
            upd = torch.addcmul(A["minus_gain1"], torch.addmm(A["b3"], A["W3"], o).sigmoid_(), A["gain2"]).mul_(innov)
            x_new.add_(upd)
            evo = (x_new - x).masked_fill_(first, 0.0)
            if not self.horizon:
                y = x_new[:self.out_dim]
            else:
                y = torch.addmm(A["out_bias"], A["out_row"], x_new)
                if self.output_adapt:
                    p = torch.addmm(A["bp"], A["Wp"], h_new).sigmoid_()
                    y += torch.addcmul(A["m_w2"], x_new, A["w2"]).mul_(p).sum(0, keepdim=True)
            new_state = torch.cat([k + 1, x_new, upd, evo, z, h_new])
            return np.ascontiguousarray(y.numpy().T), new_state.numpy().T


class LinearFilter(_ShipWaves):
    """A learned time-varying linear filter: :class:`KalmanNet`'s predict step with one learned
    gain per step of the episode in place of the GRU -- a Kalman filter whose wave frequencies,
    initial wave state and gain sequence are all fitted to the data by back-propagation:

        x(k|k-1) = F(w) x(k-1|k-1),   x(-1|-1) = [0, 0, m_w],
        x(k|k)   = x(k|k-1) + K(k) (z(k) - H x(k|k-1)),
        K(k)     = s_x / s_z * g tanh(G[min(k, n_gains - 1)] / g),

    ``G (n_gains, dim_x)`` the learned normalised gains (``n_gains`` = the episode length: the
    Riccati recursion's transient is learned step by step, its last gain holds after), soft-bounded
    by ``g = gain_bound``. The output is ``[q, q'](k|k)`` or ``H F(w)^h x(k|k)`` (Predict ids).
    The estimate is linear in the measurements, so the filter cannot adapt to an episode's sea as
    the GRU gain of :class:`KalmanNet` does; where a fixed linear filter is already near the bound
    (irregular seas) it gets there at the cost of a Kalman step. :meth:`inference_step` is the same
    step in numpy (what ``predict`` runs: a few array operations, no torch dispatch).

    State: ``[k, x(k|k) - x(-1|-1)]`` (all zeros at the episode start).
    """

    arch = "linear-filter"

    def __init__(self, out_dim: int, z_scale=1.0, y_scale=None, ship=(1.0, 0.06, 0.36), dt: float = 0.5,
                 horizon: int = 0, n_waves: int = 8, w_min: float = 0.2, w_max: float = 2.0, x_scale=None,
                 n_gains: int = 200, gain_bound: float = 2.0):
        super().__init__(out_dim, z_scale, y_scale, ship, dt, horizon, n_waves, w_min, w_max, x_scale, gain_bound)
        self.n_gains = int(n_gains)
        init = torch.zeros(self.n_gains, self.dim_x)
        init[:, 0] = 0.5  # half the innovation into the position: a stable, plausible start
        self.gain = nn.Parameter(init)

    @property
    def state_dim(self) -> int:
        return 1 + self.dim_x

    def gains(self) -> torch.Tensor:
        """``K (n_gains, dim_x)`` in physical units."""
        return self.physical_gain(self.gain)

    def forward(self, z, state):
        B, T, _ = z.shape
        F32, Fh = self._transitions()
        m0 = self._prior_mean()
        K = self.gains()
        k0 = state[:, 0].long()
        x = state[:, 1:] + m0
        outs = []
        for k in range(T):
            x_prior = x @ F32.T
            innov = z[:, k] - x_prior[:, :1]
            x = x_prior + K[torch.clamp(k0 + k, max=self.n_gains - 1)] * innov
            outs.append(x[:, :self.out_dim] if Fh is None else x @ Fh[:1].T)
        return torch.stack(outs, dim=1), torch.cat([state[:, :1] + T, x - m0], dim=-1)

    def inference_arrays(self) -> dict:
        """The trained filter as float32 numpy arrays: ``FT = F^T``, ``K``, ``m0``, ``out`` (the
        column ``(H F^h)^T`` on Predict ids, else None)."""
        with torch.no_grad():
            F32, Fh = self._transitions()
            return {"FT": np.ascontiguousarray(F32.T.numpy()), "K": self.gains().numpy().copy(),
                    "m0": self._prior_mean().numpy().copy(),
                    "out": None if Fh is None else np.ascontiguousarray(Fh[:1].T.numpy())}

    def inference_step(self, z: np.ndarray, state: np.ndarray, arrays: dict) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`KalmanNet.inference_step`: one step of :meth:`forward` in numpy, ``(y, new state)``."""
        k = state[:, 0]
        x_prior = (state[:, 1:] + arrays["m0"]) @ arrays["FT"]
        innov = z - x_prior[:, :1]
        x_prior += arrays["K"][np.minimum(k.astype(np.int64), self.n_gains - 1)] * innov
        y = x_prior[:, :self.out_dim] if arrays["out"] is None else x_prior @ arrays["out"]
        return y, np.concatenate([k[:, None] + 1, x_prior - arrays["m0"]], axis=1)


def forecast_head(y: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """The Gaussian forecasts ``(..., 2 (L + 1))`` of normalised outputs ``y~ (..., 2 (L + 1))``:
    the first half the means, the second the log standard deviations, in physical units,

        m_l = s_q y~_l,   log s_l = clip(y~_{L+1+l} + log s_q),

    clipped to :data:`ship_gym.forecast.LOG_STD_BOUNDS` as the scorer clips them (the network
    works in normalised units: a zero output is the forecast ``N(0, s_q^2)``)."""
    n = y.shape[-1] // 2
    low, high = LOG_STD_BOUNDS
    return torch.cat([y[..., :n] * scale, torch.clamp(y[..., n:] + torch.log(scale), low, high)], dim=-1)


def _mlp(n_in: int, hidden: tuple[int, ...], n_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(n_in, width), nn.Tanh()]
        n_in = width
    layers.append(nn.Linear(n_in, n_out))
    return nn.Sequential(*layers)


def build_network(arch: str, out_dim: int, **kwargs) -> _Scaled:
    """The network of a named architecture (``ARCHITECTURES``); kwargs are its constructor's."""
    classes = {net.arch: net for net in (PaperRMLP, PaperTDL, GRUEstimator, KalmanNet, LinearFilter)}
    if arch not in classes:
        raise UserInputError(f"unknown architecture {arch!r}; choose from {', '.join(ARCHITECTURES)}")
    return classes[arch](out_dim, **kwargs)


def count_parameters(net: nn.Module) -> int:
    return sum(p.numel() for p in net.parameters())


__all__ = ["ARCHITECTURES", "forecast_head", "PaperRMLP", "PaperTDL", "GRUEstimator", "KalmanNet", "LinearFilter", "build_network", "count_parameters"]
