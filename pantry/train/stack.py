"""Several seeds of one network trained as one: weights stacked on a leading seed axis.

Each step runs every seed's forward and backward in one set of batched kernels
(the paper's networks by hand in pantry/model/stacked.py, any other through
`torch.func.vmap` over the network's own forward) and updates every seed with
one Adam call. A seed's numbers must not depend on which other seeds share its stack, so:

- the forward and backward are the same batched kernels whether the stack holds
  one seed or ten (a lone seed is a stack of one), and each seed's slice of a
  batched matmul, sum or elementwise op is computed from that slice alone;
- Adam's elementwise ops run over each stacked weight whole (one tensor per
  weight, not per seed and weight: a tenth of the kernel calls for ten seeds).
  That gives each seed what it would get alone only because torch's CPU
  elementwise kernels compute an element the same way wherever it falls (in a
  vectorised block or in the scalar tail); tests/train/test_stack.py checks that
  property of the installed torch directly, beside the bytes of whole runs. The
  optional fused kernel makes no such promise, so `fused=true` still steps each
  seed's slices as tensors of their own.

tests/train/test_stack.py checks the result: a seed's weights and metrics are the
same bytes alone, first or last in a stack.
"""

from __future__ import annotations

import copy
import math

import torch
from torch import Tensor, nn
from torch.func import vmap
from torch.optim.adam import adam

from pantry.model.stacked import stacked_forward

# StackedAdam._sqrt: second moments below the smallest normal float are raised to it
# before the root where the root's share of the denominator then stays below
# 2^-26 eps, a quarter of a unit in eps's last place
SMALLEST_NORMAL = 2.0**-126
SMALLEST_DENOM_TERM = 2.0**-26


class StackedModel:
    """S copies of `models[0]`'s architecture holding each model's weights, side by side."""

    def __init__(self, models: list[nn.Module], vectorise: bool = True) -> None:
        self.template = copy.deepcopy(models[0]).to("meta")
        if list(self.template.buffers()):
            raise ValueError("stacked training supports networks without buffers")
        self.names = [name for name, _ in models[0].named_parameters()]
        # (module, attribute) of each weight in the template, where a step plugs in its tensor
        self._slots = []
        for name in self.names:
            owner, _, attr = name.rpartition(".")
            self._slots.append((self.template.get_submodule(owner), attr, name))
        self._meta = dict(self.template.named_parameters())
        self.n_seeds = len(models)
        # Every weight is a view into one flat buffer (its gradient too, see StackedAdam),
        # so that Adam updates all of them with one call per op.
        own = [dict(m.named_parameters()) for m in models]
        self.flat = torch.cat([torch.stack([o[name].detach() for o in own]).flatten() for name in self.names])
        self.params = dict(zip(self.names, self.views(self.flat), strict=True))  # name -> (S, *shape) leaf
        for p in self.params.values():
            p.requires_grad_()
        self._stacked = stacked_forward(models[0])  # hand-batched paper networks; else vmap
        # A stack of one runs the network's own forward: vmap's batching of every op costs a
        # single seed more than its network (56 % of a geometric epoch), and scenes of mixed
        # sizes take index_add_ paths that vmap cannot batch at all. The paper networks keep
        # their hand-batched form where the data allows it (a seed's bits do not depend on
        # the size of its stack, tests/train/test_stack.py).
        self.vectorise = self.n_seeds > 1 or (vectorise and self._stacked is not None)

    def forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        """Logits (S, N, C) from node features (S, N, F); `batch` (N,) is shared by the seeds."""
        if not self.vectorise:
            return self._call({name: p[0] for name, p in self.params.items()}, x[0], batch, n_graphs)[None]
        if self._stacked is not None:
            return self._stacked(self.params, x, batch, n_graphs)
        try:
            return vmap(self._call, in_dims=(0, 0, None, None))(self.params, x, batch, n_graphs)
        finally:
            self._plug(self._meta)

    def views(self, flat: Tensor) -> list[Tensor]:
        """A buffer laid out as `self.flat` seen as one (S, *shape) tensor per weight, in order."""
        out, start = [], 0
        for name in self.names:
            shape = (self.n_seeds, *self._meta[name].shape)
            size = math.prod(shape)
            out.append(flat[start : start + size].view(shape))
            start += size
        return out

    def _call(self, params: dict[str, Tensor], x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        # torch.func.functional_call does this with swaps, tie checks and pytrees: a third
        # of a small network's step. The template is this class's own, so plain assignment
        # into its parameter slots is enough.
        self._plug(params)
        return self.template(x, batch, n_graphs)

    def _plug(self, params: dict[str, Tensor]) -> None:
        for module, attr, name in self._slots:
            module._parameters[attr] = params[name]

    __call__ = forward

    def seed_state_dict(self, seed: int) -> dict[str, Tensor]:
        """The weights of the stack's `seed`-th member, as its own model's state_dict."""
        return {name: p[seed].detach().clone() for name, p in self.params.items()}

    def load_seed(self, seed: int, state: dict[str, Tensor]) -> None:
        with torch.no_grad():
            for name, p in self.params.items():
                p[seed].copy_(state[name])


class StackedAdam:
    """Adam over a StackedModel, one tensor per seed and weight; reads and writes the
    per-seed state dicts of `torch.optim.Adam(model.parameters())`, so checkpoints
    hold what a one-model optimiser would.

    Not a `torch.optim.Optimizer`: that class's methods import torch._dynamo on
    first use, seconds of start-up in every training process. A schedule sets
    `param_groups[0]["lr"]` between steps, as it would on torch's Adam.
    """

    def __init__(self, model: StackedModel, lr: float, fused: bool = False) -> None:
        self.param_groups = [dict(lr=lr, betas=(0.9, 0.999), eps=1e-8, weight_decay=0)]
        self.model, self.fused = model, fused
        # Flat buffers laid out as model.flat, seen per weight through model.views: the
        # gradients autograd accumulates into (in place: p.grad is never None), the moments.
        self._flat = (
            model.flat,
            torch.zeros_like(model.flat),
            torch.zeros_like(model.flat),
            torch.zeros_like(model.flat),
        )
        _, grad, exp_avg, exp_avg_sq = self._flat
        for p, g in zip(model.params.values(), model.views(grad), strict=True):
            p.grad = g  # kept for the whole run, so the views below stay valid
        self.exp_avg = dict(zip(model.names, model.views(exp_avg), strict=True))
        self.exp_avg_sq = dict(zip(model.names, model.views(exp_avg_sq), strict=True))
        self.count = 0  # Adam steps taken; the seeds of a stack always step together

        def views(tensors: dict[str, Tensor]) -> list[Tensor]:  # seed-major, one per (seed, weight)
            return [tensors[n][s] for s in range(model.n_seeds) for n in model.names]

        self._params = views({n: p.detach() for n, p in model.params.items()})
        self._grads = views({n: p.grad for n, p in model.params.items()})
        self._exp_avg, self._exp_avg_sq = views(self.exp_avg), views(self.exp_avg_sq)
        self._steps: list[Tensor] = []  # the fused kernel reads a step tensor per weight
        self._denom = torch.empty_like(model.flat)  # Adam's denominator, rewritten every step

    def zero_grad(self) -> None:
        self._flat[1].zero_()  # in place, never None: the weights' gradients are views of it

    @torch.no_grad()
    def step(self) -> None:
        self.count += 1
        if self.fused:
            self._fused_step()
            return
        # torch.optim.Adam's foreach path (torch/optim/adam.py, _multi_tensor_adam) op for
        # op, so the numbers are torch's: on the CPU a `_foreach_` op is the plain op on
        # each tensor in turn, and here it runs once over the flat buffer that holds them
        # all. The bias corrections are worked out once, not per tensor, since every
        # tensor has taken the same number of steps.
        group = self.param_groups[0]
        beta1, beta2 = group["betas"]
        params, grads, exp_avg, exp_avg_sq = self._flat
        exp_avg.lerp_(grads, 1 - beta1)
        exp_avg_sq.mul_(beta2)
        exp_avg_sq.addcmul_(grads, grads, value=1 - beta2)
        step_size = (group["lr"] / (1 - beta1 ** float(self.count))) * -1
        bias_correction2_sqrt = (1 - beta2 ** float(self.count)) ** 0.5
        denom = self._sqrt(exp_avg_sq, bias_correction2_sqrt)
        denom.add_(group["eps"])
        params.addcdiv_(exp_avg, denom, value=step_size)

    def _sqrt(self, exp_avg_sq: Tensor, bias_correction2_sqrt: float) -> Tensor:
        """sqrt(exp_avg_sq) / bias_correction2_sqrt into the kept buffer, as the denominator
        torch's ops give once eps is added.

        The second moments of a trained network hold many zeros (a fifth of the ten-seed
        paper run's: weights whose gradient is always zero) and this torch's square root
        is slow on zeros and subnormal floats (torch 2.13 with MKL on the AMD EPYC here,
        58 530 floats: 33 us normal, 196 us zeros, 1.3 ms subnormal). Raising everything
        below 2^-126, the smallest normal float, to 2^-126 first leaves the denominator
        unchanged: such a root is at most 2^-63, and divided by the bias correction (at
        least sqrt(1 - beta2) = 0.03) it stays below half a unit in the last place of eps
        (2^-51 for eps = 1e-8), so adding eps gives eps either way. Where that bound does
        not hold (other betas or eps), the root is torch's as it is.
        """
        denom = self._denom  # a buffer kept for the run: no allocation per step
        if 2.0**-63 / bias_correction2_sqrt <= SMALLEST_DENOM_TERM * self.param_groups[0]["eps"]:
            torch.clamp(exp_avg_sq, min=SMALLEST_NORMAL, out=denom)
            denom.sqrt_()
        else:
            torch.sqrt(exp_avg_sq, out=denom)
        return denom.div_(bias_correction2_sqrt)

    def _fused_step(self) -> None:
        group = self.param_groups[0]
        beta1, beta2 = group["betas"]
        if not self._steps:
            self._steps = [torch.tensor(float(self.count - 1)) for _ in self._params]
        adam(
            self._params,
            self._grads,
            self._exp_avg,
            self._exp_avg_sq,
            [],
            self._steps,
            fused=True,
            amsgrad=False,
            beta1=beta1,
            beta2=beta2,
            lr=group["lr"],
            weight_decay=group["weight_decay"],
            eps=group["eps"],
            maximize=False,
            capturable=False,
            differentiable=False,
            has_complex=False,
        )

    def seed_state_dict(self, seed: int) -> dict:
        """What `torch.optim.Adam(model.parameters(), lr).state_dict()` holds for this seed."""
        state = {}
        for i, name in enumerate(self.model.names):
            if self.count == 0:
                continue  # Adam has no state for a weight it never stepped
            state[i] = {
                "step": torch.tensor(float(self.count)),
                "exp_avg": self.exp_avg[name][seed].clone(),
                "exp_avg_sq": self.exp_avg_sq[name][seed].clone(),
            }
        group = dict(self.param_groups[0])
        group |= {"amsgrad": False, "maximize": False, "foreach": None, "capturable": False}
        group |= {"differentiable": False, "fused": self.fused or None, "decoupled_weight_decay": False}
        return {"state": state, "param_groups": [group | {"params": list(range(len(self.model.names)))}]}

    def load_seed(self, seed: int, saved: dict) -> None:
        """Restore the seed's moments and the step count (which the stack's seeds share)."""
        for i, name in enumerate(self.model.names):
            entry = saved["state"].get(i)
            if entry is None:
                continue
            self.count = int(entry["step"])
            self._steps = []
            self.exp_avg[name][seed].copy_(entry["exp_avg"])
            self.exp_avg_sq[name][seed].copy_(entry["exp_avg_sq"])
