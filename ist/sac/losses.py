"""The pure loss pieces of the SAC update (no state, no optimizer).

Each works on one learner's tensors or on a population's, whose tensors carry a leading member
axis: a population's loss is the sum of its members' losses, so each member's gradient is the
one it would have alone.
"""

from __future__ import annotations

import torch


def q_target(rew: torch.Tensor, terminated: torch.Tensor, next_q: torch.Tensor, next_log_prob: torch.Tensor,
             alpha: torch.Tensor | float, gamma: float) -> torch.Tensor:
    """Soft Bellman target r + gamma (1 - terminated) (min_i Q'_i(s', a') - alpha log pi(a'|s')).

    ``next_q`` has shape (2, B) (both target critics) or (B,) (already the minimum); with a
    population, (M, 2, B) and ``alpha`` of shape (M, 1).
    """
    if next_q.dim() == rew.dim() + 1:
        next_q = next_q.min(-2).values
    return rew + gamma * (1.0 - terminated) * (next_q - alpha * next_log_prob)


def critic_loss(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Sum over the critics (and members) of the mean squared TD error; ``q`` is (2, B), ``target`` (B,)."""
    return ((q - target.unsqueeze(-2)) ** 2).mean(-1).sum()


def actor_loss(q: torch.Tensor, log_prob: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """E[alpha log pi(a|s) - min_i Q_i(s, a)], ``q`` of shape (2, B) or (B,); summed over members."""
    if q.dim() == log_prob.dim() + 1:
        q = q.min(-2).values
    return (alpha * log_prob - q).mean(-1).sum()


def temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """-E[log_alpha (log pi + target_entropy)]: raises alpha while the entropy is below target."""
    if log_alpha.dim() == 1:  # population: one temperature per member, (M,) against (M, B)
        log_alpha = log_alpha.unsqueeze(-1)
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean(-1).sum()
