"""Typed schemas for every config group.

Each dataclass is the single place a hyperparameter is declared, with its default and a comment
saying what it does. The YAML files under ``conf/`` select a schema and override only what their
variant changes, so ``lfd train --cfg job`` shows every value a run will use. Hydra merges the YAML
into these schemas, which makes a misspelt key or a wrong type fail at compose time with the key's
name. Sizes that come from the environment (observation and action dims, goal keys) are never
declared here: they are read from the environment when the run starts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING


# ----------------------------------------------------------------------------------------- env
@dataclass
class EnvConfig:
    name: str = MISSING  # short name used in run directories, e.g. fetch_reach
    id: str = MISSING  # gymnasium id, e.g. FetchReach-v4; any registered id works via env.id=...
    kwargs: dict[str, Any] = field(default_factory=dict)  # passed to gymnasium.make
    num_envs: int = 1  # parallel environments; env steps count all of them
    vector_mode: str = "sync"  # sync (one process) or async (one process per env)
    normalize_obs: bool = False  # running mean/std of policy inputs, saved with checkpoints
    normalize_clip: float = 5.0  # normalised inputs are clipped to [-clip, clip]
    max_episode_steps: Optional[int] = None  # null keeps the env's own TimeLimit
    budget: int = 10_000  # default trainer.total_steps for this env: a first look, not a result


# ---------------------------------------------------------------------------------------- model
@dataclass
class ModelConfig:
    name: str = "mlp"
    hidden: list[int] = field(default_factory=lambda: [256, 256])  # hidden layer widths
    activation: str = "relu"  # relu | tanh | elu | gelu


# --------------------------------------------------------------------------------------- replay
@dataclass
class ReplayConfig:
    capacity: int = 1_000_000  # transitions kept (oldest overwritten first)
    # uniform | her | per (proportional prioritised replay, Schaul et al. 2016) | per_demos (DDPGfD:
    # demos and agent data in one prioritised pool, demos never evicted; needs demos=<id>)
    sampler: str = "uniform"
    her_strategy: str = "future"  # future | final | episode (only for sampler=her)
    her_k: int = 4  # relabelled goals per real goal: a fraction k/(k+1) of each batch is relabelled
    n_step: int = 1  # k-step returns, cut at terminations and episode ends (uniform and per samplers)
    per_alpha: float = 0.6  # priority exponent (0: uniform)
    per_beta0: float = 0.4  # importance-weight exponent at the start, annealed to 1 over the run
    per_eps: float = 1e-6  # added to |TD error| so no transition's priority is zero
    per_demo_bonus: float = 1.0  # per_demos: eps_D added to demonstrations' priorities
    per_demo_priority: str = "ddpgfd"  # per_demos: ddpgfd (delta^2 + lambda3 |grad_a Q|^2 + eps) | dqfd (|delta| + eps)


# ----------------------------------------------------------------------------------------- algo
@dataclass
class OffPolicyConfig:
    """What the off-policy loop itself reads (every replay-based algorithm has these)."""

    name: str = MISSING  # the algorithm's registry key (same as its conf/algo file name)
    batch_size: int = 256
    gamma: float = 0.99  # discount
    learning_starts: int = 1000  # env steps of uniform random actions before the first update
    train_every: int = 1  # env steps (per env) between update phases
    updates_per_step: float = 1.0  # gradient updates per env step (num_envs counted)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    # Demonstrations; all off unless demos=<dataset id> is given.
    demo_share: float = 0.0  # fraction of each batch drawn from the demos (Nair et al.: 128 of 1024)
    demo_reset_prob: float = 0.0  # fraction of training episodes started from a recorded demo state
    pretrain_updates: int = 0  # updates on demo batches alone before any interaction (DQfD, DDPGfD)
    adversary: str = "gail"  # the discriminator reward=imitation|mix trains: gail (airl needs an on-policy algo)


@dataclass
class ActorCriticConfig(OffPolicyConfig):
    tau: float = 0.005  # polyak factor for target networks
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    bc_weight: float = 0.0  # Nair et al.'s behaviour-cloning loss on demo rows, relative to -mean Q
    q_filter: bool = True  # apply the BC loss only where Q(s, a_demo) > Q(s, pi(s))


@dataclass
class SACConfig(ActorCriticConfig):
    name: str = "sac"
    alpha_lr: float = 3e-4  # learning rate of log(alpha)
    init_alpha: float = 1.0  # initial entropy temperature
    autotune_alpha: bool = True  # tune alpha towards target_entropy (Haarnoja et al. 2018b)
    target_entropy: Optional[float] = None  # null: -dim(action)


@dataclass
class TD3Config(ActorCriticConfig):
    name: str = "td3"
    policy_delay: int = 2  # critic updates per actor/target update
    exploration_noise: float = 0.1  # std of Gaussian action noise while collecting (actions in [-1, 1])
    target_noise: float = 0.2  # std of target policy smoothing noise
    target_noise_clip: float = 0.5


@dataclass
class DDPGConfig(ActorCriticConfig):
    name: str = "ddpg"
    exploration_noise: float = 0.1  # std of Gaussian action noise while collecting (actions in [-1, 1])


@dataclass
class DDPGfDConfig(DDPGConfig):
    """DDPG from demonstrations (Vecerik et al. 2017); the replay is algo.replay.sampler=per_demos."""

    name: str = "ddpgfd"
    n_step_loss: int = 5  # n of the n-step critic loss, beside the 1-step one
    n_step_weight: float = 1.0  # lambda1
    priority_grad_weight: float = 1.0  # lambda3: priorities get lambda3 |grad_a Q(s, mu(s))|^2
    pretrain_updates: int = 1000  # demo-only updates before interaction


@dataclass
class DQNConfig(OffPolicyConfig):
    name: str = "dqn"
    lr: float = 5e-4
    target_update_every: int = 500  # updates between hard copies into the target network
    double: bool = True  # double DQN target (van Hasselt et al. 2016)
    dueling: bool = True  # value + advantage streams (Wang et al. 2016)
    eps_start: float = 1.0  # epsilon-greedy exploration, linear from eps_start ...
    eps_end: float = 0.05  # ... to eps_end ...
    exploration_steps: int = 20_000  # ... over this many acting steps (after learning_starts)
    huber: bool = True  # Huber TD loss (as in the Nature DQN); false: squared error
    grad_clip: float = 10.0  # max gradient norm (0: no clipping)
    margin_weight: float = 0.0  # DQfD's lambda2 on the large-margin loss (0: plain DQN)


@dataclass
class DQfDConfig(DQNConfig):
    name: str = "dqfd"
    n_step_loss: int = 10  # n of the n-step loss J_n (Hester et al.: 10)
    n_step_weight: float = 1.0  # lambda1
    margin_weight: float = 1.0  # lambda2 on J_E = max_a [Q(s,a) + l(a_E, a)] - Q(s, a_E), demo rows only
    margin: float = 0.8  # l(a_E, a) for a != a_E
    l2: float = 1e-5  # lambda3, as Adam weight decay
    demo_share: float = 0.25  # fixed demo share of each batch (the paper: priorities with a demo bonus)
    pretrain_updates: int = 2000  # demo-only updates before interaction


@dataclass
class OnPolicyConfig:
    """What the on-policy loop reads (PPO, TRPO, and GAIL/AIRL built on them)."""

    name: str = MISSING
    n_steps: int = 2048  # env steps per env in each rollout (rollout size: n_steps * env.num_envs)
    gamma: float = 0.99
    gae_lambda: float = 0.95  # GAE's lambda (Schulman et al. 2016)
    normalize_advantage: bool = True
    lr: float = 3e-4  # Adam step size (PPO: policy and value; TRPO: the BC warm start only)
    log_std_init: float = 0.0  # initial log std of the Gaussian policy (continuous actions)
    batch_size: int = 64  # minibatch size of the gradient steps
    adversary: str = "gail"  # the discriminator reward=imitation|mix trains: gail | airl | gcl
    demo_reset_prob: float = 0.0  # fraction of training episodes started from a recorded demo state
    bc_warmstart_updates: int = 0  # maximum-likelihood steps on the demos before the first rollout


@dataclass
class PPOConfig(OnPolicyConfig):
    name: str = "ppo"
    epochs: int = 10  # passes over each rollout
    clip: float = 0.2  # epsilon of the clipped ratio
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5  # 0: no clipping
    target_kl: Optional[float] = None  # stop a rollout's epochs once approx KL > 1.5 target_kl (null: never)


@dataclass
class TRPOConfig(OnPolicyConfig):
    name: str = "trpo"
    max_kl: float = 0.01  # delta: the trust region's mean KL(pi_old || pi)
    cg_iters: int = 10  # conjugate-gradient iterations for F x = g
    cg_damping: float = 0.1  # F + damping * I
    line_search_steps: int = 10
    line_search_decay: float = 0.8  # step fraction shrinks by this each line-search step
    vf_lr: float = 1e-3  # value network: Adam regression on the returns
    vf_epochs: int = 5


# ------------------------------------------------------------------------------- demos / expert
@dataclass
class DemosConfig:
    dataset: Optional[str] = None  # a Minari dataset id, e.g. fetch_reach/scripted-v0 (`demos=<id>` sets it)
    episodes: Optional[int] = None  # a subset of this many episodes, chosen by seed (null: all)
    root: Optional[str] = None  # Minari's data root (null: $MINARI_DATASETS_PATH or ~/.minari/datasets)


@dataclass
class ExpertConfig:
    name: str = "scripted"  # scripted | checkpoint | random
    path: Optional[str] = None  # checkpoint: an lfd run directory or checkpoints/step_<n>
    noise: float = 0.0  # std of Gaussian noise on the expert's actions while collecting


@dataclass
class CollectConfig:
    env: EnvConfig = MISSING
    expert: ExpertConfig = MISSING
    episodes: int = 100  # episodes to keep
    seed: int = 0  # episode i is reset with seed + attempt number
    success_only: bool = True  # drop failed episodes (for envs that report is_success)
    max_attempts: Optional[int] = None  # give up after this many episodes (null: 10 x episodes)
    dataset: Optional[str] = None  # null: <env.name>/<expert.name>-v0
    root: Optional[str] = None  # Minari's data root (null: $MINARI_DATASETS_PATH or ~/.minari/datasets)


@dataclass
class BCConfig:
    name: str = "bc"
    policy: str = "gaussian"  # gaussian: maximum likelihood of a state-dependent Gaussian | deterministic: MSE
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 0.0
    max_updates: int = 5000  # gradient steps (the metrics' step counts these)
    holdout_fraction: float = 0.1  # episodes held out for early stopping (at least one when there are two)
    check_every: int = 250  # updates between held-out action-error checks
    patience: int = 8  # checks without improvement before stopping; the best weights are kept
    eval_every: int = 1000  # updates between environment evaluations (0: only at the end)


@dataclass
class BCRNNConfig(BCConfig):
    name: str = "bc_rnn"
    window: int = 10  # past observations the GRU sees (robomimic's BC-RNN uses 10)
    # robomimic uses a 2 x 400 LSTM; a 1 x 128 GRU trains ~10x faster on a CPU (set these to match it)
    rnn_hidden: int = 128
    rnn_layers: int = 1


@dataclass
class DAggerConfig(BCConfig):
    name: str = "dagger"
    iterations: int = 8  # rounds of: roll out, label with the expert, aggregate, retrain
    episodes_per_iteration: int = 5  # learner rollouts labelled per round
    initial_expert_episodes: int = 5  # expert-only episodes before the first round (when no demos are given)
    beta0: float = 1.0  # probability the expert acts at round 0 ...
    beta_decay: float = 0.5  # ... times this each round: beta_i = beta0 * decay^i (Ross et al.'s schedule)
    updates_per_iteration: int = 1000  # BC updates on the aggregate after each round
    max_updates: int = 1000  # updates before the first round


# ------------------------------------------------------------------------ reward / randomisation
@dataclass
class DiscriminatorConfig:
    """The adversary behind reward=imitation|mix (GAIL's D, or AIRL's g and h)."""

    input: str = "sa"  # sa: D(s, a) | s: D(s) | ss: D(s, s') (AIRL's g: sa or s)
    # null: the whole policy input; or a list of indices and named fields, e.g. [object_pos, object_rot,
    # desired_goal] on Fetch (Zhu et al.: hide the arm's proprioception); names: see the README
    features: Optional[list[Any]] = None
    hidden: list[int] = field(default_factory=lambda: [100, 100])  # the GAIL paper's 100 x 100 tanh
    activation: str = "tanh"
    lr: float = 3e-4
    batch_size: int = 256  # policy rows and demo rows per discriminator step (each)
    # Discriminator steps: `updates` every `update_every` env steps. Off-policy: a round every
    # update_every steps; on-policy: one round per rollout, of updates * rollout size / update_every steps.
    updates: int = 5
    update_every: int = 50
    grad_penalty: float = 10.0  # lambda of (|grad logit| - 1)^2 on interpolates (DAC); 0: off
    entropy_bonus: float = 0.0  # c_H on D's Bernoulli entropy (GAIL reference code: 1e-3)
    spectral_norm: bool = False  # spectral normalisation of every linear layer
    normalize: bool = True  # running mean/std of the discriminator's inputs
    # gail: -log(1 - D) (>= 0; the GAIL paper's -log D, whose D is P(policy)) | log_d: log D (<= 0).
    # With absorbing states both are unbiased; on CartPole log_d learned faster (README). AIRL: f - log pi
    reward_form: str = "gail"
    # DAC's absorbing state: terminations lead to a learned absorbing state valued r_abs / (1 - gamma),
    # so neither reward form biases episodes towards ending or not ending (GAIL's and AIRL's)
    absorbing: bool = True


@dataclass
class RewardConfig:
    name: str = "task"  # task | imitation | mix | learned
    lam: float = 0.0  # mix: weight of the imitation term, r = lam r_imitation + (1 - lam) r_task
    normalize: bool = False  # divide each term by its running std before mixing
    path: Optional[str] = None  # learned: a finished gail/airl run (or checkpoint) whose reward is reused
    discriminator: DiscriminatorConfig = field(default_factory=DiscriminatorConfig)


@dataclass
class RandomisationConfig:
    name: str = "none"  # none: the simulator as shipped (domain randomisation arrives later)


# ------------------------------------------------------------------------------ logger / trainer
@dataclass
class WandbConfig:
    mode: str = "disabled"  # disabled | offline | online (online needs an account)
    project: str = "lfd"
    entity: Optional[str] = None


@dataclass
class LoggerConfig:
    tensorboard: bool = True  # TensorBoard events in <run>/tb
    wandb: WandbConfig = field(default_factory=WandbConfig)
    live: str = "auto"  # auto (rich display on a terminal, plain lines otherwise) | rich | plain


@dataclass
class TrainerConfig:
    total_steps: int = "${env.budget}"  # type: ignore[assignment]  # env steps of the whole run
    log_every: int = 1000  # env steps between metric lines
    eval_every: int = 2000  # env steps between evaluations (0: only at the end)
    eval_episodes: int = 10  # episodes per evaluation, deterministic policy
    checkpoint_every: int = 10_000  # env steps between checkpoints (one is always written at the end)
    keep_checkpoints: int = 3  # older step_<n> directories are deleted (0 keeps all)
    save_replay: bool = True  # put the replay buffer in checkpoints so resume is exact
    objective: str = "return"  # what a sweep's job returns (the Optuna sweeper maximises it): return | success


@dataclass
class TrainConfig:
    algo: Any = MISSING
    env: EnvConfig = MISSING
    model: ModelConfig = MISSING
    reward: RewardConfig = MISSING
    randomisation: RandomisationConfig = MISSING
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    demos: DemosConfig = field(default_factory=DemosConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)  # DAgger's teacher
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    seed: int = 0  # seeds numpy, torch, python's random and the environments
    device: str = "cpu"  # cpu | cuda | cuda:N
    threads: int = 1  # torch intra-op threads; 1 avoids oversubscription in sweeps
    runs_root: str = "runs"  # run directories go under here
    resume: Optional[str] = None  # a run directory to continue
    deterministic_torch: bool = False  # torch.use_deterministic_algorithms (slower on GPU)


ALGO_SCHEMAS = {"ppo": PPOConfig, "trpo": TRPOConfig, "sac": SACConfig, "td3": TD3Config, "ddpg": DDPGConfig,
                "ddpgfd": DDPGfDConfig, "dqn": DQNConfig, "dqfd": DQfDConfig, "bc": BCConfig, "bc_rnn": BCRNNConfig,
                "dagger": DAggerConfig}


def plain(node):
    """A config node as plain attributes (types.SimpleNamespace, recursively; lists stay lists).

    Reading an attribute of an OmegaConf node costs about 75 us; an update reads a dozen, which
    made DQN's loop 35% config lookups. Agents, loops and the reward function keep this copy.
    """
    from types import SimpleNamespace

    from omegaconf import OmegaConf

    def convert(x):
        return SimpleNamespace(**{k: convert(v) for k, v in x.items()}) if isinstance(x, dict) else x

    return convert(OmegaConf.to_container(node, resolve=True)) if OmegaConf.is_config(node) else node


def register_schemas() -> None:
    """Put the schemas in Hydra's ConfigStore, where conf/*.yaml find them by their defaults."""
    cs = ConfigStore.instance()
    cs.store(name="train_schema", node=TrainConfig)
    cs.store(name="collect_schema", node=CollectConfig)
    for name, schema in ALGO_SCHEMAS.items():
        cs.store(group="schema/algo", name=name, node=schema)
    cs.store(group="schema/env", name="env", node=EnvConfig)
    cs.store(group="schema/model", name="mlp", node=ModelConfig)
    cs.store(group="schema/reward", name="task", node=RewardConfig)
    cs.store(group="schema/randomisation", name="none", node=RandomisationConfig)
    cs.store(group="schema/logger", name="logger", node=LoggerConfig)
