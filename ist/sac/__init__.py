"""Soft Actor-Critic: the one SAC that DIAYN, the transfer methods and the SAC baseline share.

The algorithm is the SAC of Haarnoja et al. (2018) with automatic temperature tuning, as in
CleanRL's ``sac_continuous_action.py`` (the anchor in REFERENCE.md), written for speed on a
small CPU. The package, one concern a module:

* ``nets``: the tanh-Gaussian :class:`Actor`, :class:`StackedActor` (M actors as stacked
  weights) and :class:`TwinQ`, the twin critics as one stacked network (weights
  ``(2, in, out)``, evaluated with ``torch.baddbmm``: both critics cost one batched product per
  layer and one optimizer);
* ``losses``: the pure loss pieces (:func:`q_target`, :func:`critic_loss`, :func:`actor_loss`,
  :func:`temperature_loss`);
* ``optim``: :class:`Adam`, a foreach Adam that ``torch.compile`` traces into the update's graph;
* ``buffer``: :class:`Batch` and the preallocated :class:`ReplayBuffer`;
* ``config``: :class:`SACConfig`, :func:`resolve_device`, :func:`keep_freed_memory`;
* ``agent``: :class:`SAC`, one learner; the whole gradient step (target, critic loss, backward,
  Adam step, actor loss, backward, Adam step, temperature step, Polyak target update) is one
  function, :meth:`SAC._update_step`, compiled by ``torch.compile`` when ``SACConfig.compile``
  is true (eager otherwise, same numerics up to float rounding);
* ``population``: :class:`PopulationSAC`, M independent learners (own weights, Adam state,
  temperature, buffer, generators and env) as stacked parameters, so one compiled update
  advances all M with batched products; member i follows ``SAC(seed=seeds[i])`` up to float
  rounding;
* ``loop``: :func:`train` (one learner) and :func:`train_population` (M), one shared loop;
* ``cli``: ``python -m ist.sac ENV_ID --steps N --seed S --json`` trains on any Gymnasium env id
  with a continuous (Box) action space and prints one JSON object.

Inside the update: gradients come from ``torch.autograd.grad`` and feed :class:`Adam`; the
target update is one ``torch._foreach_lerp_``; random numbers (batch indices and the two
reparameterisation noises) are drawn outside the compiled function from the agent's own
``torch.Generator``, so compiled and eager updates consume identical random streams; nothing
calls ``.item()``: losses come back as tensors. ``SACConfig.dtype = "bfloat16"`` runs the
update's matrix products under bf16 autocast (AMX on this CPU); weights, optimizer state and
losses stay fp32.

Choices, where implementations differ:

* log-std is squashed smoothly into ``[LOG_STD_MIN, LOG_STD_MAX] = [-5, 2]`` with a tanh
  (CleanRL), so its gradient never dies at a clamp;
* the tanh correction ``log(1 - tanh(u)^2)`` is computed in the exact, stable form
  ``2 (log 2 - u - softplus(-2u))`` instead of adding an epsilon;
* the temperature loss is ``-(log_alpha * (log_pi + target_entropy)).mean()`` (SB3's form,
  whose gradient does not scale with alpha);
* the actor loss differentiates through the *online* twin Q (min of the two) with the Q
  weights detached, so the actor step never writes gradients into the critic;
* terminations mask the bootstrap term; time-limit truncations bootstrap (``train`` stores
  ``terminated``, never ``truncated``).

Speed (benchmarks/README.md, 2-core CPU, obs 17 / act 6 / 2x256 / batch 256): the compiled
update runs about 2.2x a CleanRL-style eager update, ``compile=False`` about 1.3x; a population
of 8 about 2.4x in member-updates per second (fp32) and 5.3x (bf16). The update is bound by
its products and by memory traffic (Adam reads and writes 16 bytes a parameter a step), not by
dispatch, so stacking learners gains little in fp32 and most through bf16 products. The first
compile of a given set of shapes takes about 35 s on 2 cores; torch's on-disk inductor cache
brings later compiles of the same shapes down to about 5 s. Threads: this package never calls
``torch.set_num_threads``; on a CPU shared with other busy processes use 1 thread (2 threads
then stall on each other, 10-50x slower); on an idle machine use all cores.
"""

from ist.sac.agent import SAC
from ist.sac.buffer import Batch, ReplayBuffer
from ist.sac.cli import main
from ist.sac.config import SACConfig, keep_freed_memory, resolve_device
from ist.sac.loop import TrainResult, check_box_action_space, episode_seed, train, train_population
from ist.sac.losses import actor_loss, critic_loss, q_target, temperature_loss
from ist.sac.nets import (
    LOG_STD_MAX,
    LOG_STD_MIN,
    Actor,
    StackedActor,
    TwinQ,
    fp32_baddbmm,
    mlp,
    squash_log_std,
    squashed_sample,
    tanh_gaussian_log_prob,
)
from ist.sac.optim import Adam
from ist.sac.population import PopulationSAC

__all__ = [
    "LOG_STD_MAX", "LOG_STD_MIN", "Actor", "Adam", "Batch", "PopulationSAC", "ReplayBuffer", "SAC",
    "SACConfig", "StackedActor", "TrainResult", "TwinQ", "actor_loss", "check_box_action_space",
    "critic_loss", "episode_seed", "fp32_baddbmm", "keep_freed_memory", "main", "mlp", "q_target",
    "resolve_device", "squash_log_std", "squashed_sample", "tanh_gaussian_log_prob", "temperature_loss",
    "train", "train_population",
]
