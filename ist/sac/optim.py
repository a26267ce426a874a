"""A foreach Adam that ``torch.compile`` traces into the update's graph, per member when stacked."""

from __future__ import annotations

from typing import Any, Sequence

import torch


def _per_member(t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """A (M,) tensor shaped to broadcast against ``like`` of shape (M, ...)."""
    return t.reshape(t.shape[0], *([1] * (like.dim() - 1)))


class Adam:
    """Adam (Kingma & Ba, 2015; PyTorch's defaults, no weight decay) over a list of tensors.

    Written with ``torch._foreach_*`` ops and a tensor step count so that ``torch.compile``
    traces it into the update's graph (``torch.optim.Adam``'s fused kernel and ``zero_grad``
    break graphs). ``step(grads)`` takes the gradients explicitly (``torch.autograd.grad``), so
    no ``.grad`` fields are kept or zeroed. Matches ``torch.optim.Adam`` up to float rounding.

    With ``members=M`` every tensor has a leading member axis and each member keeps its own step
    count; ``step(grads, mask)`` then advances only the members where the bool ``mask`` (M,) is
    true and leaves the others' parameters and moments bit-for-bit unchanged.
    """

    def __init__(self, params, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8,
                 members: int | None = None) -> None:
        self.params = list(params)
        self.lr, self.betas, self.eps = float(lr), betas, float(eps)
        self.exp_avg = [torch.zeros_like(p, requires_grad=False) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p, requires_grad=False) for p in self.params]
        shape = () if members is None else (members,)
        self.steps = torch.zeros(shape, dtype=torch.float32, device=self.params[0].device)

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor], mask: torch.Tensor | None = None) -> None:
        if mask is not None:
            return self._masked_step(list(grads), mask)
        beta1, beta2 = self.betas
        grads = list(grads)
        self.steps.add_(1)
        torch._foreach_lerp_(self.exp_avg, grads, 1 - beta1)  # m <- beta1 m + (1 - beta1) g
        torch._foreach_mul_(self.exp_avg_sq, beta2)  # v <- beta2 v + (1 - beta2) g^2
        torch._foreach_addcmul_(self.exp_avg_sq, grads, grads, 1 - beta2)
        step_size = self.lr / (1 - beta1**self.steps)
        bias_correction2_sqrt = (1 - beta2**self.steps).sqrt()
        denom = torch._foreach_sqrt(self.exp_avg_sq)
        torch._foreach_div_(denom, bias_correction2_sqrt)
        torch._foreach_add_(denom, self.eps)
        update = torch._foreach_div(self.exp_avg, denom)
        torch._foreach_mul_(update, step_size)
        torch._foreach_sub_(self.params, update)  # p <- p - lr m_hat / (sqrt(v_hat) + eps)

    def _masked_step(self, grads: list[torch.Tensor], mask: torch.Tensor) -> None:
        """The same step per member, selected by ``torch.where`` (NaN-safe for members left out)."""
        beta1, beta2 = self.betas
        self.steps.add_(mask.to(self.steps.dtype))
        step_size = self.lr / (1 - beta1**self.steps)  # (M,); inf for a member never stepped, discarded below
        bias_correction2_sqrt = (1 - beta2**self.steps).sqrt()
        for p, m, v, g in zip(self.params, self.exp_avg, self.exp_avg_sq, grads, strict=True):
            keep = _per_member(mask, p)
            m_new = torch.lerp(m, g, 1 - beta1)
            v_new = torch.addcmul(v * beta2, g, g, value=1 - beta2)
            denom = v_new.sqrt() / _per_member(bias_correction2_sqrt, p) + self.eps
            p_new = p - _per_member(step_size, p) * (m_new / denom)
            m.copy_(torch.where(keep, m_new, m))
            v.copy_(torch.where(keep, v_new, v))
            p.copy_(torch.where(keep, p_new, p))

    def state_dict(self) -> dict[str, Any]:
        return {"exp_avg": [t.clone() for t in self.exp_avg], "exp_avg_sq": [t.clone() for t in self.exp_avg_sq],
                "steps": self.steps.clone(), "lr": self.lr, "betas": list(self.betas), "eps": self.eps}

    def load_state_dict(self, d: dict[str, Any]) -> None:
        with torch.no_grad():
            for dst, src in zip(self.exp_avg + self.exp_avg_sq, list(d["exp_avg"]) + list(d["exp_avg_sq"]), strict=True):
                dst.copy_(src)
            self.steps.copy_(d["steps"])
        self.lr, self.betas, self.eps = float(d["lr"]), tuple(d["betas"]), float(d["eps"])
