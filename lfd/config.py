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
class PixelsConfig:
    """What env.obs=pixels renders (lfd/envs/pixels.py): MuJoCo's offscreen renderer, needs MUJOCO_GL=egl|osmesa."""

    width: int = 84  # frame width in pixels
    height: int = 84  # frame height in pixels
    # a camera name of the model; null: the env's default (free) camera, or Fetch's external_camera_0
    camera: Optional[str] = None
    frame_stack: int = 3  # frames stacked along the channel axis: obs (C * frame_stack, H, W), uint8
    grayscale: bool = False  # one luminance channel per frame instead of RGB
    # a proprioceptive vector beside the frames, for actor and critic: qvel on MuJoCo envs, the gripper's
    # entries of Fetch's observation (grip_pos, gripper_state, grip_velp, gripper_vel); obs {observation, proprio}
    proprio: bool = False


@dataclass
class EnvConfig:
    name: str = MISSING  # short name used in run directories, e.g. fetch_reach
    id: str = MISSING  # gymnasium id, e.g. FetchReach-v4; any registered id works via env.id=...
    kwargs: dict[str, Any] = field(default_factory=dict)  # passed to gymnasium.make
    num_envs: int = 1  # parallel environments; env steps count all of them
    vector_mode: str = "sync"  # sync (one process) or async (one process per env)
    normalize_obs: bool = False  # running mean/std of policy inputs, saved with checkpoints
    normalize_clip: float = 5.0  # normalised inputs are clipped to [-clip, clip]
    # HER runs (sampler=her) with normalize_obs: update the statistics with each finished episode's
    # transitions, goals relabelled as HER samples them (as the HER baselines do), not per step with
    # the episode's desired goal; false keeps the per-step update. No effect without HER. Default on:
    # SAC+HER FetchReach, seeds 0-2, reached eval success 1.0 at the same steps either way (2.5k-3k).
    normalize_relabelled_goals: bool = True
    max_episode_steps: Optional[int] = None  # null keeps the env's own TimeLimit
    budget: int = 10_000  # default trainer.total_steps for this env: a first look, not a result
    # What randomisation=dynamics|adr samples on this env unless randomisation.params names its own:
    # label -> [low, high] (a factor on every element of the field named by the label), or
    # {field: <model field or list>, names: <pattern(s)>, range: [low, high], mode: scale|add|log_uniform}
    dynamics: dict[str, Any] = field(default_factory=dict)
    # The noisy-TV probe (lfd/envs/noisy_tv.py), on every env lfd builds (training and evaluation):
    # off (false) | always: noisy_tv_dims channels of uniform noise in [-1, 1] appended to the (flat Box)
    # observation at every step | action: one extra action switches the TV on for that step (zeros
    # otherwise): Discrete(n) gets action n, which also repeats the previous env action (0 at an
    # episode's first step); a Box gets one more dimension, > 0 switches it on. Goal (Dict) envs are refused.
    noisy_tv: str = "off"
    noisy_tv_dims: int = 4  # channels the TV appends to the observation
    # What the networks observe: state (the env's own vector) | pixels (rendered frames, uint8 (C * k, H, W),
    # env.pixels.*; MuJoCo envs and Fetch (frames as the goal dict's observation, goals kept as vectors) with
    # algo=sac|td3|sac_her|td3_her and model=cnn for now; the state stays in info["state"]). With pixels,
    # normalize_obs normalises the vectors beside the frames (goal, proprio) and the asymmetric critic's state
    obs: str = "state"
    pixels: PixelsConfig = field(default_factory=PixelsConfig)  # env.obs=pixels: the renderer's settings


# ---------------------------------------------------------------------------------------- model
@dataclass
class ModelConfig:
    name: str = "mlp"  # mlp (vector observations) | cnn (env.obs=pixels: a conv encoder, then MLP heads)
    hidden: list[int] = field(default_factory=lambda: [256, 256])  # hidden layer widths (model=cnn: of the heads)
    activation: str = "relu"  # relu | tanh | elu | gelu
    # model=cnn only (SAC-AE / DrQ's encoder): conv_layers 3x3 convolutions of conv_channels each, the first
    # with stride 2, the rest stride 1, ReLU; then Linear to encoder_features, LayerNorm, tanh. Pixels /255.
    conv_layers: int = 4
    conv_channels: int = 32
    encoder_features: int = 50  # the features actor and critic heads read (one encoder, trained by the critic)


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
    batch_size: int = 256  # transitions per gradient update
    gamma: float = 0.99  # discount
    learning_starts: int = 1000  # env steps before the first update, acting at random (a residual policy: as its base)
    train_every: int = 1  # env steps (per env) between update phases
    updates_per_step: float = 1.0  # gradient updates per env step (num_envs counted)
    replay: ReplayConfig = field(default_factory=ReplayConfig)  # storage and sampler: algo.replay.*
    # Demonstrations; all off unless demos=<dataset id> is given.
    demo_share: float = 0.0  # fraction of each batch drawn from the demos (Nair et al.: 128 of 1024)
    demo_reset_prob: float = 0.0  # fraction of training episodes started from a recorded demo state
    pretrain_updates: int = 0  # updates on demo batches alone before any interaction (DQfD, DDPGfD)
    adversary: str = "gail"  # the discriminator reward=imitation|mix trains: gail (airl needs an on-policy algo)


@dataclass
class ActorCriticConfig(OffPolicyConfig):
    tau: float = 0.005  # polyak factor for target networks
    actor_lr: float = 3e-4  # Adam step size of the actor
    critic_lr: float = 3e-4  # Adam step size of the critics
    # The actor loss with demos (Nair et al. 2018): q_weight * (-mean Q) + bc_weight * (mean over demo
    # rows of the Q-filtered ||pi(s) - a_demo||^2). The paper's lambda1 = 1e-3 and lambda2 = 1/N_D on
    # the summed BC loss are q_weight=0.001, bc_weight=1 (BC 1000x the Q term); lfd's default keeps 1, 1.
    bc_weight: float = 0.0  # lambda2 (x N_D): weight of the behaviour-cloning loss on demo rows
    q_weight: float = 1.0  # lambda1: weight of -mean Q(s, pi(s)) in the actor loss
    q_filter: bool = True  # apply the BC loss only where Q(s, a_demo) > Q(s, pi(s))
    # Residual policy learning (Silver et al. 2018; Johannink et al. 2019): the action is clip(base(s) +
    # residual(s)) and the algorithm learns the residual, which starts at exactly 0 (the first policy is the
    # base; warm-up steps act with it, not at random). The base controller: none (a plain policy) | scripted
    # (lfd's scripted expert for env.id) | checkpoint (the policy of algo.residual_path)
    residual: str = "none"
    # residual=checkpoint: an lfd run directory or checkpoints/step_<n>; its policy is copied into this run's
    # checkpoints, so `lfd eval` and resume do not need it afterwards
    residual_path: Optional[str] = None
    residual_scale: float = 1.0  # the residual's range: [-scale, scale] in [-1, 1] action units (small: near the base)
    # updates of the critic alone before the residual's first step, so a critic that has not yet learnt
    # the base's values does not pull the policy off it (Silver et al. froze the actor for at least 2,000)
    residual_burn_in: int = 2000
    # weight of the mean squared residual (in [-1, 1] action units) in the actor loss: the residual moves only
    # where the critic's gain outweighs it (the HER baselines' action_l2, 1.0, which Silver et al. kept)
    residual_l2: float = 1.0
    # env.obs=pixels (sac, td3): none | shift (DrQ, Kostrikov et al. 2020: every sampled obs and next_obs padded
    # by 4 pixels, border repeated, and randomly cropped back, independently per row; one draw, K = M = 1)
    augment: str = "none"
    # The asymmetric actor-critic (Pinto et al. 2018), env.obs=pixels model=cnn (sac, td3): the critics and target
    # critics read the env's state vector (info["state"], kept in replay as state/next_state beside the frames)
    # through an MLP, no encoder; the actor reads the frames through model=cnn's encoder, which the actor's loss
    # (and algo.aux's) then trains, since the critic no longer reads it (so DrQ-style sharing is not possible)
    asymmetric: bool = False
    # An auxiliary loss on the actor's image features (Pinto et al. predict object and goal positions), with
    # asymmetric=true: null | none (off) | state (an MLP head predicts the full state vector, mean squared error;
    # it trains the encoder too, in the actor's step: TD3's every policy_delay updates) | grip_pos | object_pos
    # (Fetch: the gripper's or the object's position, at their offsets in its observation). Logged as train/aux_loss
    aux: Optional[str] = None
    aux_weight: float = 1.0  # the aux loss's weight in the actor's step (>= 0)


@dataclass
class SACConfig(ActorCriticConfig):
    name: str = "sac"
    alpha_lr: float = 3e-4  # learning rate of log(alpha)
    init_alpha: float = 1.0  # initial entropy temperature
    autotune_alpha: bool = True  # tune alpha towards target_entropy (Haarnoja et al. 2018b)
    target_entropy: Optional[float] = None  # null: -dim(action)


@dataclass
class MBPOConfig(SACConfig):
    """MBPO (Janner et al. 2019): SAC trained mostly on short rollouts of a learned model (dynamics=ensemble)
    branched from real states. The off-policy loop's keys (batch_size, updates_per_step, learning_starts,
    replay.*) and SAC's keep their meaning: algo.replay is D_env, the real transitions."""

    name: str = "mbpo"
    learning_starts: int = 500  # env steps at random before the first model fit and the first update
    # SAC updates per env step (the paper: 10 on InvertedPendulum, 20-40 elsewhere; 5 keeps a CPU run short)
    updates_per_step: float = 5.0
    model_train_every: int = 250  # env steps between fits of the model on all of D_env (the paper: 250)
    rollout_every: int = 250  # env steps between rounds of model rollouts (the paper: 250, after each fit)
    # Start states per round, drawn uniformly from D_env (the paper: 100k). At updates_per_step=5 this keeps each
    # model row's reuse near the paper's: SAC draws it about 15 times while D_model holds it at k = 1 (the
    # paper: about 6 on InvertedPendulum, 12 on Hopper); 400, lfd's earlier default, drew each ~760 times. A
    # round of 20k one-step rollouts takes ~0.2 s on one CPU core, the round's 1,250 SAC updates ~10 s.
    rollout_batch: int = 20_000
    # The rollout length k: [start_step, end_step, k_min, k_max], k_min before start_step, then linear in the
    # env step up to k_max at end_step (the paper's schedule; Hopper: [20000, 100000, 1, 15]); k is rounded down
    rollout_length: list[int] = field(default_factory=lambda: [0, 10000, 1, 1])
    # D_model keeps the rollouts of this many epochs (of epoch_length env steps each), then the oldest go
    model_retain_epochs: int = 1
    epoch_length: int = 1000  # env steps per epoch, for model_retain_epochs (the paper's 1000)
    real_ratio: float = 0.05  # share of each SAC batch drawn from D_env; the rest from D_model (the paper: 0.05)
    # Where a model rollout stops: auto -- the env's own termination where lfd knows it from s'
    # (InvertedPendulum: |pole angle| > 0.2; Hopper: its healthy z, angle and state ranges), else none |
    # none: rollouts never terminate (they are k steps long; Pendulum-v1 never terminates anyway)
    termination: str = "auto"
    # A model row's reward: auto -- the env's own from (s, a, s') where lfd knows it (InvertedPendulum's healthy
    # reward, Pendulum's, Reacher's: lfd/envs/known.py), else the model's reward head | known (refused where
    # lfd does not know it) | learned: the model's reward head everywhere (the paper's)
    reward: str = "auto"


@dataclass
class TD3Config(ActorCriticConfig):
    name: str = "td3"
    policy_delay: int = 2  # critic updates per actor/target update
    exploration_noise: float = 0.1  # std of Gaussian action noise while collecting (actions in [-1, 1])
    target_noise: float = 0.2  # std of target policy smoothing noise
    target_noise_clip: float = 0.5  # the smoothing noise is clipped to [-c, c]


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
    lr: float = 5e-4  # Adam step size of the Q-network
    target_update_every: int = 500  # updates between hard copies into the target network
    double: bool = True  # double DQN target (van Hasselt et al. 2016)
    dueling: bool = True  # value + advantage streams (Wang et al. 2016)
    eps_start: float = 1.0  # epsilon-greedy exploration, linear from eps_start ...
    eps_end: float = 0.05  # ... to eps_end ...
    exploration_steps: int = 20_000  # ... over this many acting steps (after learning_starts)
    huber: bool = True  # Huber TD loss (as in the Nature DQN); false: squared error
    grad_clip: float = 10.0  # max gradient norm (0: no clipping)
    margin_weight: float = 0.0  # DQfD's lambda2 on the large-margin loss (0: plain DQN)
    l2: float = 0.0  # Adam weight decay (DQfD's lambda3)


@dataclass
class BootstrappedDQNConfig(DQNConfig):
    """Bootstrapped DQN (Osband et al. 2016): K Q-heads on one torso, each trained on its own bootstrap
    mask of the replay and sampled once per episode to act (lfd/algos/bootstrapped_dqn.py)."""

    name: str = "bootstrapped_dqn"
    heads: int = 10  # K: Q-heads on the shared torso, each with its own double-DQN target
    mask_prob: float = 0.5  # p of each transition's Bernoulli bootstrap mask per head (1.0: every head sees every row)
    eps_start: float = 0.0  # no epsilon-greedy: sampling a head per episode is the exploration ...
    eps_end: float = 0.0  # ... (DQN's schedule still applies if these are raised)


@dataclass
class DQfDConfig(DQNConfig):
    name: str = "dqfd"
    n_step_loss: int = 10  # n of the n-step loss J_n (Hester et al.: 10)
    n_step_weight: float = 1.0  # lambda1
    margin_weight: float = 1.0  # lambda2 on J_E = max_a [Q(s,a) + l(a_E, a)] - Q(s, a_E), demo rows only
    margin: float = 0.8  # l(a_E, a) for a != a_E
    l2: float = 1e-5  # lambda3
    demo_share: float = 0.25  # fixed demo share of each batch (the paper: priorities with a demo bonus)
    pretrain_updates: int = 2000  # demo-only updates before interaction


@dataclass
class OnPolicyConfig:
    """What the on-policy loop reads (PPO, TRPO, and GAIL/AIRL built on them)."""

    name: str = MISSING
    n_steps: int = 2048  # env steps per env in each rollout (rollout size: n_steps * env.num_envs)
    gamma: float = 0.99  # discount
    gae_lambda: float = 0.95  # GAE's lambda (Schulman et al. 2016)
    normalize_advantage: bool = True  # advantages scaled to mean 0, std 1 per minibatch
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
    vf_coef: float = 0.5  # weight of the value loss
    ent_coef: float = 0.0  # weight of the entropy bonus
    max_grad_norm: float = 0.5  # 0: no clipping
    target_kl: Optional[float] = None  # stop a rollout's epochs once approx KL > 1.5 target_kl (null: never)


@dataclass
class TRPOConfig(OnPolicyConfig):
    name: str = "trpo"
    max_kl: float = 0.01  # delta: the trust region's mean KL(pi_old || pi)
    cg_iters: int = 10  # conjugate-gradient iterations for F x = g
    cg_damping: float = 0.1  # F + damping * I
    line_search_steps: int = 10  # backtracking steps before the update is skipped
    line_search_decay: float = 0.8  # step fraction shrinks by this each line-search step
    vf_lr: float = 1e-3  # value network: Adam regression on the returns
    vf_epochs: int = 5  # passes of value regression per rollout


# ------------------------------------------------------------------------------ planners
@dataclass
class PlannerConfig:
    """What the planning loop reads (lqr, ilqr): controllers that act by planning on a model of the
    dynamics (the `dynamics` group) rather than by a learned policy. They make no gradient updates:
    trainer.total_steps counts the env steps they act for, and evaluations score the controller."""

    name: str = MISSING  # the algorithm's registry key (same as its conf/algo file name)
    # What the planner minimises. auto: the env's own -reward where lfd computes it from (s, a)
    # (Pendulum-v1: angle^2 + 0.1 theta_dot^2 + 0.001 u^2), else quadratic | reward: that -reward
    # (an error where lfd does not know it) | quadratic: sum_t dx'Q dx + du'R du, dx = x - setpoint
    # (in the state's tangent space), du = u - action_setpoint; iLQR adds terminal_weight dx_T'Q dx_T.
    # The run's log says which cost it uses.
    cost: str = "auto"
    # x*, the quadratic cost's target: a planning state, (qpos, qvel) on MuJoCo envs (plus act for
    # models with activations), (theta, theta_dot) on Pendulum-v1; null: the env's initial state
    # (init_qpos, init_qvel: upright for InvertedPendulum and InvertedDoublePendulum)
    setpoint: Optional[list[float]] = None
    # u*, in the env's action units; null: the action that holds x* (least squares on the model; 0 at rest)
    action_setpoint: Optional[list[float]] = None
    # Q's diagonal, one weight per tangent coordinate (positions, then velocities); null: 1 per
    # position, 0.1 per velocity
    state_weights: Optional[list[float]] = None
    action_weights: Optional[list[float]] = None  # R's diagonal, one per action dimension; null: 0.01 each


@dataclass
class LQRConfig(PlannerConfig):
    """Infinite-horizon LQR about (setpoint, action_setpoint); the cost's Q and R are its weights."""

    name: str = "lqr"


@dataclass
class ILQRConfig(PlannerConfig):
    """iLQR as model-predictive control: replans every env step from the true state."""

    name: str = "ilqr"
    # env steps each plan looks ahead (Pendulum-v1: 0.05 s each). On Pendulum-v1, 15 to 30 score
    # about -145 from its 10 evaluation starts and swing up from rest hanging down; 40 and 50 score
    # -178 and -211 (more long ways round), and 40 finds no swing-up from hanging
    horizon: int = 25
    iterations: int = 5  # iLQR iterations at most per env step, warm-started from the last plan shifted by one
    first_iterations: int = 50  # iterations at most for an episode's first plan (no plan to warm-start from)
    terminal_weight: float = 1.0  # the plan's final state costs this times its per-step state cost
    # Levenberg-Marquardt regularisation of the backward pass (Tassa et al. 2012): V_xx + mu I
    mu_init: float = 1.0  # mu at the start of every solve
    mu_min: float = 1e-6  # a mu shrinking below this becomes 0
    mu_max: float = 1e10  # a solve stops when mu must grow past this (no step lowers the cost)
    mu_factor: float = 2.0  # Delta_0: mu grows by at least this factor after a failed step, shrinks after a success
    line_search_steps: int = 10  # forward-pass step sizes tried per iteration: alpha = 1, 1/2, 1/4, ...
    # Stop when an iteration improves the cost by less than this fraction, or changes no control by
    # more than this fraction of the action range
    tolerance: float = 1e-4
    # On a learned model (dynamics=ensemble|mlp|gn|residual) only, as PETS: the first env steps act
    # uniformly at random (the model's first data), then the model is refitted on all data this often
    random_steps: int = 200
    train_every: int = 200


@dataclass
class PETSConfig:
    """PETS (Chua et al. 2018): model-predictive control on a learned model (dynamics=ensemble|mlp).
    Every env step a sampling planner (algo.planner) searches action sequences on the model, all
    candidates and their particles rolled out as one batch, and the first action is taken; the
    model is refitted on all transitions so far every algo.train_every env steps. The planning loop
    drives it: trainer.total_steps counts env steps (the random ones included)."""

    name: str = "pets"
    # The sequence optimiser (lfd/algos/shooting.py): random (random shooting) | cem (as PETS) |
    # icem (Pinneri et al. 2020: coloured noise, kept elites, a shrinking population) |
    # mppi (Williams et al. 2017: every sample weighted by exp((R - max R) / temperature))
    planner: str = "cem"
    horizon: int = 25  # env steps each plan looks ahead (PETS' cartpole: 25)
    population: int = 200  # candidate sequences per iteration (PETS: 400-500; fewer keep a CPU under ~1 s/step)
    elites: int = 20  # best candidates the Gaussian is refitted to (PETS: 40; ignored by random shooting)
    iterations: int = 5  # refits per env step (PETS: 5; random shooting does one round)
    alpha: float = 0.1  # the weight the old mean and std keep at each refit (PETS' and iCEM's 0.1)
    beta: float = 2.0  # icem: the noise's power spectrum is 1/f^beta (0 white; iCEM's 2-2.5 brown-ish)
    keep_fraction: float = 0.3  # icem: this fraction of the elites joins the next iteration's samples
    population_decay: float = 1.25  # icem: iteration i samples max(population / decay^i, 2 elites)
    # mppi: the weights' temperature, in units of a plan's return (lower: closer to the best sample alone)
    temperature: float = 1.0
    noise_std: float = 0.3  # mppi: the perturbations' std, a fraction of the action's half-range (fixed)
    # mppi: each sampled sequence low-passed, a_t <- (1 - s) a_t + s a_{t-1} (0: off; mbrl-lib's 1 - beta)
    smoothing: float = 0.0
    particles: int = 20  # samples of the model's randomness per candidate (PETS: 20; dynamics=mlp: use 1)
    # What the plan maximises. auto: the env's reward where lfd computes it from (s, a, s') -- Pendulum-v1:
    # -(angle^2 + 0.1 theta_dot^2 + 0.001 u^2) at s; InvertedPendulum-v5: +1 for every step whose s'
    # is finite with |pole angle| <= 0.2 rad, up to the first that is not (the env ends there); Reacher-v5:
    # -w_dist ||fingertip - target|| - w_ctrl ||a||^2 at s' (the env's weights) -- else the model's
    # learned reward head | known: that reward (an error where lfd has none) | learned.
    # The run's log says which one it uses.
    reward: str = "auto"
    random_steps: int = 200  # the first env steps act uniformly at random (the model's first data)
    train_every: int = 200  # env steps between refits of the model on all data (the first at random_steps)


# ------------------------------------------------------------------------------- demos / expert
@dataclass
class DemosConfig:
    dataset: Optional[str] = None  # a Minari dataset id, e.g. fetch_reach/scripted-v0 (`demos=<id>` sets it)
    episodes: Optional[int] = None  # a subset of this many episodes, chosen by seed (null: all)
    # keep every n-th transition of each episode, from an offset drawn per episode by seed (Ho & Ermon's
    # MuJoCo datasets: 20); for learners of independent transitions: bc, dagger, the discriminator's rows
    subsample: int = 1
    root: Optional[str] = None  # Minari's data root (null: $MINARI_DATASETS_PATH or ~/.minari/datasets)
    # An algorithm that needs demos, given none, on an env with a scripted expert: collect (once) and
    # use <env.name>/scripted-v0 (50 episodes); false: stop with an error instead
    collect: bool = True


@dataclass
class ExpertConfig:
    name: str = "scripted"  # scripted | checkpoint | random
    path: Optional[str] = None  # checkpoint: an lfd run directory or checkpoints/step_<n>
    noise: float = 0.0  # std of Gaussian noise on the expert's actions while collecting


@dataclass
class FramesConfig:
    """The frames `lfd demos collect video=true` renders beside the states (lfd/envs/frames.py)."""

    width: int = 64  # frame width in pixels
    height: int = 64  # frame height in pixels
    camera: Optional[str] = None  # a camera name of a gymnasium MuJoCo model; null: the env's default view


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
    # Collect under domain randomisation (randomisation=dynamics ...): each step records the episode's
    # parameters with its simulator state, so demo-state resets and `lfd demos validate` restore both
    randomisation: Any = field(default_factory=lambda: RandomisationConfig())
    # Record the rendered frame of every observation (uint8, in each episode's infos["frames"]): a demo
    # video for reward=video (frames.* set its size and camera)
    video: bool = False
    frames: FramesConfig = field(default_factory=FramesConfig)


@dataclass
class BCConfig:
    """Behaviour cloning. Its budget is trainer.total_steps and its evaluations trainer.eval_every,
    both counted in gradient updates (the metrics' ``step`` counts updates for bc, bc_rnn, dagger)."""

    name: str = "bc"
    policy: str = "gaussian"  # gaussian: maximum likelihood of a state-dependent Gaussian | deterministic: MSE
    batch_size: int = 256  # (observation, action) pairs per update
    lr: float = 1e-3  # AdamW step size
    weight_decay: float = 0.0  # AdamW weight decay
    holdout_fraction: float = 0.1  # episodes held out for early stopping (at least one when there are two)
    check_every: int = 250  # updates between held-out action-error checks
    patience: int = 8  # checks without improvement before stopping; the best weights are kept


@dataclass
class BCRNNConfig(BCConfig):
    name: str = "bc_rnn"
    window: int = 10  # past observations the GRU sees (robomimic's BC-RNN uses 10)
    # robomimic uses a 2 x 400 LSTM; a 1 x 128 GRU trains ~10x faster on a CPU (set these to match it)
    rnn_hidden: int = 128
    rnn_layers: int = 1


@dataclass
class HBCConfig(BCConfig):
    """Hierarchical BC (robomimic's HBC, Mandlekar et al. 2020): a cVAE proposes a subgoal (the
    observation ``subgoal_horizon`` steps ahead) every ``subgoal_horizon`` steps; a goal-conditioned
    BC policy (model.hidden, algo.policy as for bc) acts towards it. Both train together on the demos;
    early stopping watches the low level's held-out action error given the true future observation."""

    name: str = "hbc"
    subgoal_horizon: int = 10  # k: subgoals are s_{t+k} (clipped at the episode's end); a new one every k steps
    latent: int = 16  # z's size in the cVAE q(z | s_t, s_{t+k}), p(s_{t+k} | s_t, z); its prior is N(0, I)
    kl_weight: float = 0.1  # beta in  loss = ||s_{t+k} - decode(s_t, z)||^2 + beta * KL(q || N(0, I))
    vae_hidden: list[int] = field(default_factory=lambda: [256, 256])  # hidden widths of the encoder and decoder
    # Acting: mean decodes z = 0 (the prior's mean) when acting deterministically (evaluation) and samples
    # z ~ N(0, I) otherwise | sample: always samples z (plain HBC: one sample, no value function to pick)
    subgoal: str = "mean"


@dataclass
class DAggerConfig(BCConfig):
    """DAgger: ``initial_updates`` on the first data, then rounds of rolling out, labelling and
    ``updates_per_iteration`` updates until trainer.total_steps updates are spent."""

    name: str = "dagger"
    episodes_per_iteration: int = 5  # learner rollouts labelled per round
    initial_expert_episodes: int = 5  # expert-only episodes before the first round (when no demos are given)
    beta0: float = 1.0  # probability the expert acts at round 0 ...
    beta_decay: float = 0.5  # ... times this each round: beta_i = beta0 * decay^i (Ross et al.'s schedule)
    updates_per_iteration: int = 1000  # BC updates on the aggregate after each round
    initial_updates: int = 1000  # updates before the first round


# ------------------------------------------------------------------------ reward / randomisation
@dataclass
class DiscriminatorConfig:
    """The adversary behind reward=imitation|mix (GAIL's D, or AIRL's g and h)."""

    input: str = "sa"  # sa: D(s, a) | s: D(s) | ss: D(s, s') (AIRL's g: sa or s)
    # null: the whole policy input; or a list of indices and named fields, e.g. [object_pos, object_rot,
    # desired_goal] on Fetch (Zhu et al.: hide the arm's proprioception); names: see the README
    features: Optional[list[Any]] = None
    hidden: list[int] = field(default_factory=lambda: [100, 100])  # the GAIL paper's 100 x 100 tanh
    activation: str = "tanh"  # relu | tanh | elu | gelu
    lr: float = 3e-4  # Adam step size of the discriminator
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
class RNDConfig:
    """Random network distillation (Burda et al. 2018): the error of a predictor of a fixed random net."""

    hidden: list[int] = field(default_factory=lambda: [128, 128])  # predictor's and target's hidden layers
    embedding: int = 64  # output width of the target and the predictor
    predictor_fraction: float = 0.25  # share of each batch the predictor trains on (CleanRL's update_proportion)
    obs_clip: float = 5.0  # whitened observations are clipped to [-obs_clip, obs_clip]


@dataclass
class ICMConfig:
    """Intrinsic curiosity module (Pathak et al. 2017): forward-model error in a learned feature space."""

    hidden: list[int] = field(default_factory=lambda: [64, 64])  # feature net, inverse and forward models
    features: int = 32  # width of the feature space phi(s)
    forward_weight: float = 0.2  # beta of (1 - beta) L_inverse + beta L_forward (the paper's 0.2)
    obs_clip: float = 5.0  # whitened states are clipped to [-obs_clip, obs_clip]


@dataclass
class DisagreementConfig:
    """Self-supervised exploration via disagreement (Pathak et al. 2019): variance across forward models."""

    members: int = 5  # forward models in the ensemble (at least 2: the bonus is their variance)
    hidden: list[int] = field(default_factory=lambda: [64, 64])  # each member's hidden layers
    obs_clip: float = 5.0  # whitened states are clipped to [-obs_clip, obs_clip]


@dataclass
class CountConfig:
    """SimHash counts (Tang et al. 2017): bonus 1 / sqrt(n(phi(s)))."""

    bits: int = 32  # k: sign bits of the random projection phi(s) = sgn(A g(s))
    encoder: str = "raw"  # raw: g(s) = the whitened state | autoencoder: g(s) = an autoencoder's rounded sigmoid latent
    latent: int = 16  # width of the autoencoder's latent (encoder=autoencoder)
    hidden: list[int] = field(default_factory=lambda: [64])  # autoencoder's hidden layers
    # The whitening of states is fitted on the first `warmup` observed states and then frozen, so a
    # state keeps its hash; counts made before the freeze are dropped then. 0: no whitening (raw states)
    warmup: int = 1000
    obs_clip: float = 5.0  # whitened states are clipped to [-obs_clip, obs_clip]


@dataclass
class EpisodicConfig:
    """Episodic curiosity through reachability (Savinov et al. 2018): novelty against an episodic
    memory of embeddings, judged by a comparator trained to tell reachable pairs of observations."""

    embedding: int = 32  # width of the embedding E(s) the comparator reads
    hidden: list[int] = field(default_factory=lambda: [64, 64])  # hidden layers of E and of the comparator C
    reachable_steps: int = 5  # k: pairs at most k steps apart in an episode are labelled reachable
    negative_gap: int = 25  # pairs at least this many steps apart are labelled unreachable (the paper's gamma k)
    memory: int = 200  # embeddings kept per env and episode (a random one is replaced when full)
    novelty_threshold: float = 0.5  # an observation at least this novel (1 - similarity) is added to memory
    similarity_percentile: float = 90.0  # similarity = this percentile of C(e, m) over the memory's m (the paper's 90)
    # Recent steps kept per env to draw the comparator's training pairs from (a ring, with episode
    # ids), which also holds each step's collection-time bonus: at least the rollout (algo.n_steps)
    trajectory_steps: int = 2048


@dataclass
class IntrinsicConfig:
    """Settings shared by every exploration bonus, and each bonus's own (reward.intrinsic.<bonus>.*)."""

    lr: float = 1e-3  # Adam step size of the bonus's networks
    batch_size: int = 256  # rows per training step
    # Training steps: `updates` every `update_every` env steps (off-policy, on replay); on-policy,
    # updates * rollout size / update_every steps on each rollout.
    updates: int = 1
    update_every: int = 4
    # Each bonus is divided by the running std of its discounted return (RND's normalisation), with
    # this discount; the return runs across episode ends (intrinsic returns are non-episodic)
    gamma: float = 0.99
    normalize: bool = True
    normalize_window: int = 1000  # the std is over about this many recent returns (0: all of them)
    # On-policy algorithms: `shared` adds the bonus to the task's reward before one value head; `separate`
    # gives it its own head V_I with the non-episodic return above (this gamma), advantage A_E + A_I
    # (Burda et al. 2018). Off-policy critics learn the summed reward.
    value_head: str = "shared"  # shared | separate
    rnd: RNDConfig = field(default_factory=RNDConfig)
    icm: ICMConfig = field(default_factory=ICMConfig)
    disagreement: DisagreementConfig = field(default_factory=DisagreementConfig)
    count: CountConfig = field(default_factory=CountConfig)
    episodic: EpisodicConfig = field(default_factory=EpisodicConfig)


@dataclass
class RewardConfig:
    """reward=task: the environment's own reward, unchanged."""

    name: str = "task"  # task | imitation | mix | learned | video
    # An exploration bonus added to any reward form: r = ... + bonus_weight * r_intrinsic (lfd/rewards/intrinsic)
    bonus: str = "none"  # none | rnd | icm | disagreement | count | episodic
    bonus_weight: float = 0.1  # beta, the weight of the (normalised) intrinsic term
    intrinsic: IntrinsicConfig = field(default_factory=IntrinsicConfig)


@dataclass
class ImitationRewardConfig(RewardConfig):
    """reward=imitation: the discriminator's reward alone (algo.adversary picks GAIL, AIRL or GCL)."""

    name: str = "imitation"
    normalize: bool = False  # divide each reward term by its running std before they are summed
    discriminator: DiscriminatorConfig = field(default_factory=DiscriminatorConfig)


@dataclass
class MixRewardConfig(ImitationRewardConfig):
    """reward=mix (Zhu et al. 2018): r = lam r_imitation + (1 - lam) r_task."""

    name: str = "mix"
    lam: float = 0.5  # weight of the imitation term; 0 and 1 give the pure rewards exactly


@dataclass
class LearnedRewardConfig(RewardConfig):
    """reward=learned: the frozen reward of a finished gail/airl/gcl run."""

    name: str = "learned"
    path: Optional[str] = None  # a finished gail/airl/gcl run directory (or one of its checkpoints)


@dataclass
class VideoEmbeddingConfig:
    """reward=video's frame embedding phi, trained by temporal distance classification before RL starts."""

    dim: int = 32  # embedding size
    channels: int = 16  # width of phi's three convolutions
    steps: int = 500  # Adam steps of TDC on the demo video
    lr: float = 1e-3
    batch_size: int = 64  # frame pairs per step
    # lower edges of the temporal-distance bins: [0], [1], [2], [3-4], [5-20], [21-200] (Aytar et al. 2018)
    bins: list[int] = field(default_factory=lambda: [0, 1, 2, 3, 5, 21, 201])
    # Refresh phi during RL: every refresh_every env steps (0: never), refresh_steps more TDC steps on pairs
    # from the demo video (half of them) and the agent's last agent_episodes finished episodes. Rewards in
    # replay keep the phi they were collected with; only new transitions see the refreshed one.
    refresh_every: int = 0
    refresh_steps: int = 100
    agent_episodes: int = 8


@dataclass
class VideoCheckpointConfig:
    """reward.form=checkpoint: rewards for reaching the demo's checkpoints in order (Aytar et al. 2018)."""

    every: int = 5  # a checkpoint every N demo frames (the paper: 16, on longer videos); the last frame is one
    alpha: float = 0.9  # reached: cos(phi(o_t), phi(checkpoint)) > alpha
    skip: int = 1  # the next checkpoint or up to this many after it may be the one reached
    reward: float = 0.5  # paid once per checkpoint per episode


@dataclass
class VideoRewardConfig(RewardConfig):
    """reward=video: imitation from a single demo video (frames only), r = lam r_video + (1 - lam) r_task."""

    name: str = "video"
    video: Optional[str] = None  # a dataset id with frames (`lfd demos collect video=true`) or a .npy/.npz/.mp4 file
    episode: int = 0  # which episode of a dataset is the video
    root: Optional[str] = None  # Minari's data root for a dataset id (null: $MINARI_DATASETS_PATH or ~/.minari/datasets)
    form: str = "checkpoint"  # checkpoint (Aytar et al.) | dense: -|phi(o_t) - phi(o_demo_t)| / 2, time-aligned
    lam: float = 1.0  # weight of the video term: 1 alone, 0.5 mixed with the task reward, 0 the task reward exactly
    normalize: bool = False  # divide each term by its running std before they are summed
    # The agent's frames when the policy observes states: rendered beside them at this size (null: the
    # video's); with env.obs=pixels they are the observation's newest frame (env.pixels.*)
    width: Optional[int] = None
    height: Optional[int] = None
    camera: Optional[str] = None  # a camera of a gymnasium MuJoCo model for the agent's frames (null: default view)
    resize: bool = False  # resize the video to the agent's frame size where they differ (false: an error)
    embedding: VideoEmbeddingConfig = field(default_factory=VideoEmbeddingConfig)
    checkpoint: VideoCheckpointConfig = field(default_factory=VideoCheckpointConfig)


REWARD_SCHEMAS = {"task": RewardConfig, "imitation": ImitationRewardConfig, "mix": MixRewardConfig,
                  "learned": LearnedRewardConfig, "video": VideoRewardConfig}


@dataclass
class ObservationNoiseConfig:
    """Perturbations of what the policy observes (the goal entries of a goal dict stay exact)."""

    noise_std: float = 0.0  # std of Gaussian noise added every step (observation units)
    bias_std: float = 0.0  # std of a per-episode constant offset, drawn at reset
    latency: int = 0  # the policy sees the observation of k steps ago (the first one repeated at reset)
    drop_prob: float = 0.0  # probability a step's observation is dropped (the previous one is seen again)


@dataclass
class ActionNoiseConfig:
    """Perturbations of what reaches the actuators (continuous actions; latency also for discrete)."""

    noise_std: float = 0.0  # std of Gaussian noise, as a fraction of each dimension's range
    latency: int = 0  # the env applies the action of k steps ago (zeros, or action 0, at first)
    repeat_prob: float = 0.0  # probability the env executes last step's executed action again ("sticky" actions)
    gain_error: float = 0.0  # per episode, each dimension is scaled by U(1 - g, 1 + g)


@dataclass
class ADRConfig:
    """Automatic domain randomisation (OpenAI et al. 2019, "Solving Rubik's Cube with a Robot Hand").

    Each parameter's range starts at ``initial`` (a factor, e.g. [1, 1] for the nominal model) and may
    grow up to its ``range`` (the limits). With probability ``boundary_prob`` an episode pins one
    parameter to one of its current bounds; the episode's performance goes to that bound's buffer;
    when the buffer holds ``buffer_size`` results its mean >= ``high_threshold`` widens the bound by
    ``delta``, <= ``low_threshold`` narrows it (never inside ``initial``), and the buffer is emptied.
    """

    boundary_prob: float = 0.5  # p_b: share of episodes that evaluate a boundary
    buffer_size: int = 10  # m: results per bound before it moves
    low_threshold: float = 0.0  # t_L (in units of `metric`)
    high_threshold: float = 0.0  # t_H: must be > t_L (adr.yaml and the env set real values)
    delta: float = 0.05  # how far a bound moves per decision (in the parameter's factor units)
    metric: str = "return"  # return (the episode's task return) | success (its final is_success)
    initial: list[float] = field(default_factory=lambda: [1.0, 1.0])  # starting range of every parameter


@dataclass
class RandomisationConfig:
    """The `randomisation` group: what of the simulator changes from episode to episode.

    Options: none | dynamics | observation | action | visual | adr, composable as a list
    (randomisation=[dynamics,observation]). The parts that are zero or empty do nothing.
    """

    name: str = "none"  # the option chosen (the last one of a list: each part sets only its own keys)
    # Dynamics: label -> range or spec (see env.dynamics). Empty: the env's own env.dynamics.
    params: dict[str, Any] = field(default_factory=dict)
    dynamics: bool = False  # sample params every episode (randomisation=dynamics or adr sets it)
    observation: ObservationNoiseConfig = field(default_factory=ObservationNoiseConfig)
    action: ActionNoiseConfig = field(default_factory=ActionNoiseConfig)
    # Visuals (rendered frames only: videos, pixel observations): factors and offsets per episode
    visual: dict[str, Any] = field(default_factory=dict)
    adr: Optional[ADRConfig] = None  # set by randomisation=adr: the ranges widen while the policy succeeds
    observe: bool = False  # append the sampled parameter factors to the observation (privileged info)
    evaluate: bool = False  # evaluate under the randomisation too (default: on the nominal env)


# ------------------------------------------------------------------------------------ dynamics
@dataclass
class DynamicsConfig:
    """The `dynamics` group: the model a planner predicts the next state with. none for every
    model-free algorithm; true (algo=lqr|ilqr): the env's own dynamics, known exactly (the MuJoCo
    simulator; Pendulum-v1's equations); ensemble | mlp (algo=pets): learned from the run's
    transitions; residual (algo=pets): the nominal simulator plus a learned correction; gn (algo=pets):
    a graph network over the MuJoCo model's bodies and joints."""

    name: str = "none"  # none | true (`dynamics=true`)


@dataclass
class TrueDynamicsConfig(DynamicsConfig):
    name: str = "true"
    # MuJoCo envs' Jacobians: finite-difference step (mjd_transitionFD, or of the env step under RK4)
    fd_eps: float = 1e-6
    fd_centered: bool = True  # centred differences: twice the steps of one-sided ones, error O(eps^2)


@dataclass
class LearnedDynamicsConfig(DynamicsConfig):
    """A model learned on the run's transitions (lfd/dynamics/learned.py): (s, a) -> (s' - s, r)."""

    hidden: int = 200  # units per hidden layer (PETS: 200)
    layers: int = 3  # hidden layers, SiLU (PETS: 3-4)
    lr: float = 1e-3  # Adam's learning rate
    weight_decay: float = 5e-5  # Adam's L2 penalty (PETS' code: 2.5e-5 to 1e-4 by layer)
    batch_size: int = 64  # rows per gradient step, per member (PETS: 32)
    epochs: int = 50  # passes over the training split at most per fit
    patience: int = 5  # a fit stops after this many epochs in which no member's held-out MSE gained `improvement`
    # the relative fall in a member's held-out MSE that counts as a gain for `patience` (Janner et al.'s MBPO
    # code and mbrl-lib: 0.01); any fall still keeps that member's weights
    improvement: float = 0.01
    holdout_fraction: float = 0.2  # share of transitions held out for early stopping and elite choice


@dataclass
class EnsembleDynamicsConfig(LearnedDynamicsConfig):
    """PETS' probabilistic ensemble: Gaussian members on bootstrap resamples, elites propagate."""

    name: str = "ensemble"
    members: int = 7  # Gaussian MLPs, one batched computation (PETS: 5; mbrl-lib: 7)
    elites: int = 5  # the members with the lowest held-out MSE, which carry the particles
    # ts1: each particle draws a new elite every step | tsinf: each keeps the one it drew (Chua et al.'s TS1, TSinf)
    propagation: str = "tsinf"


@dataclass
class MLPDynamicsConfig(LearnedDynamicsConfig):
    """One deterministic MLP trained by squared error: the baseline the ensemble is compared against."""

    name: str = "mlp"


@dataclass
class ResidualDynamicsConfig(LearnedDynamicsConfig):
    """Residual physics (lfd/dynamics/residual.py): the nominal MuJoCo simulator (the env as shipped)
    plus one deterministic MLP trained on real transitions to predict x' - f_sim(x, u)."""

    name: str = "residual"
    hidden: int = 64  # units per hidden layer of the correction (it learns a small error, not the physics)
    layers: int = 2  # hidden layers, SiLU
    epochs: int = 200  # passes over the training split at most per fit
    patience: int = 20  # a fit stops after this many epochs without a held-out MSE `improvement` better
    fd_eps: float = 1e-6  # the simulator's Jacobians (linearise): finite-difference step, as dynamics=true's
    fd_centered: bool = True  # centred differences: twice the steps of one-sided ones, error O(eps^2)


@dataclass
class GNDynamicsConfig(LearnedDynamicsConfig):
    """A graph network as a learnable physics engine (Sanchez-Gonzalez et al. 2018; lfd/dynamics/graph.py):
    bodies are nodes, joints edges, built from the env's MjModel; predicts each joint's change."""

    name: str = "gn"
    hidden: int = 128  # units per hidden layer of every MLP (encoders, GN blocks, decoders)
    layers: int = 2  # hidden layers per MLP, SiLU
    latent: int = 64  # size of each node's, edge's and the global's latent vector
    message_steps: int = 2  # GN blocks (message-passing steps) between encoder and decoder
    # Gaussian noise on the input state while training, times each coordinate's spread in the data
    # (the target is then the true next state from the noisy one): robustness to rollout drift
    noise_std: float = 0.01
    batch_size: int = 128  # rows (graphs) per gradient step
    epochs: int = 100  # passes over the training split at most per fit
    patience: int = 10  # a fit stops after this many epochs without a held-out MSE `improvement` better
    # env: the nodes' masses are those of the env each transition came from and each plan is made in
    # (read off the simulator: under randomisation=dynamics the episode's sampled masses); nominal: the
    # masses of the env as built, always (the model is not told what the randomiser changed)
    masses: str = "env"


DYNAMICS_SCHEMAS = {"none": DynamicsConfig, "true": TrueDynamicsConfig, "ensemble": EnsembleDynamicsConfig,
                    "mlp": MLPDynamicsConfig, "residual": ResidualDynamicsConfig, "gn": GNDynamicsConfig}


# ------------------------------------------------------------------------------ logger / trainer
@dataclass
class WandbConfig:
    mode: str = "disabled"  # disabled | offline | online (online needs an account)
    project: str = "lfd"  # the wandb project runs are logged to
    entity: Optional[str] = None  # the wandb team or user (null: your default)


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
    reward: Any = MISSING  # one of REWARD_SCHEMAS
    randomisation: RandomisationConfig = MISSING
    dynamics: Any = MISSING  # one of DYNAMICS_SCHEMAS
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
                "hbc": HBCConfig,
                "dagger": DAggerConfig, "lqr": LQRConfig, "ilqr": ILQRConfig, "pets": PETSConfig,
                "mbpo": MBPOConfig, "bootstrapped_dqn": BootstrappedDQNConfig}


def extra_n_step(algo) -> int:
    """n of the n-step view a sampler attaches beside the 1-step one (DQfD's and DDPGfD's J_n; 0: none)."""
    return algo.n_step_loss if isinstance(algo, (DQfDConfig, DDPGfDConfig)) else 0


# ------------------------------------------------------------------- one typed config per run
# Range rules by field name, applied wherever the name occurs in the tree: (low, high, low_open).
# A value outside is a one-line error at compose time, before any env or network is built.
RANGES: dict[str, tuple] = {
    "total_steps": (1, None, False), "batch_size": (1, None, False), "eval_episodes": (1, None, False),
    "num_envs": (1, None, False), "threads": (1, None, False), "seed": (0, None, False),
    "capacity": (1, None, False), "n_steps": (1, None, False), "epochs": (1, None, False),
    "log_every": (0, None, False), "eval_every": (0, None, False), "checkpoint_every": (0, None, False),
    "keep_checkpoints": (0, None, False), "learning_starts": (0, None, False), "train_every": (1, None, False),
    "updates_per_step": (0.0, None, True), "gamma": (0.0, 1.0, False), "gae_lambda": (0.0, 1.0, False),
    "tau": (0.0, 1.0, True), "demo_share": (0.0, 1.0, False), "demo_reset_prob": (0.0, 1.0, False),
    "lam": (0.0, 1.0, False), "n_step": (1, None, False), "her_k": (0, None, False),
    "holdout_fraction": (0.0, 1.0, False), "improvement": (0.0, 1.0, False), "updates": (1, None, False),
    "update_every": (1, None, False),
    "max_kl": (0.0, None, True), "clip": (0.0, None, True), "patience": (1, None, False),
    "check_every": (1, None, False), "iterations": (1, None, False), "exploration_steps": (0, None, False),
    "target_update_every": (1, None, False), "policy_delay": (1, None, False), "init_alpha": (0.0, None, True),
    "q_weight": (0.0, None, False), "bc_weight": (0.0, None, False),
    "noise_std": (0.0, None, False), "bias_std": (0.0, None, False), "latency": (0, None, False),
    "drop_prob": (0.0, 1.0, False), "repeat_prob": (0.0, 1.0, False), "gain_error": (0.0, 1.0, False),
    "boundary_prob": (0.0, 1.0, False), "buffer_size": (1, None, False), "delta": (0.0, None, True),
    "residual_scale": (0.0, 2.0, True), "residual_burn_in": (0, None, False), "residual_l2": (0.0, None, False),
    "horizon": (1, None, False), "first_iterations": (1, None, False), "terminal_weight": (0.0, None, False),
    "mu_init": (0.0, None, False), "mu_min": (0.0, None, False), "mu_max": (0.0, None, True),
    "mu_factor": (1.0, None, True), "line_search_steps": (1, None, False), "tolerance": (0.0, None, False),
    "fd_eps": (0.0, None, True), "population": (1, None, False), "elites": (1, None, False),
    "members": (1, None, False), "particles": (1, None, False), "alpha": (0.0, 1.0, False),
    "keep_fraction": (0.0, 1.0, False), "population_decay": (1.0, None, False), "random_steps": (0, None, False),
    "layers": (1, None, False), "weight_decay": (0.0, None, False),
    "bonus_weight": (0.0, None, False), "predictor_fraction": (0.0, 1.0, True), "obs_clip": (0.0, None, True),
    "forward_weight": (0.0, 1.0, False), "bits": (1, None, False), "reachable_steps": (1, None, False),
    "negative_gap": (1, None, False), "novelty_threshold": (0.0, 1.0, False),
    "similarity_percentile": (0.0, 100.0, False), "trajectory_steps": (1, None, False),
    "memory": (1, None, False), "warmup": (0, None, False), "latent": (1, None, False),
    "normalize_window": (0, None, False), "embedding": (1, None, False), "features": (1, None, False),
    "real_ratio": (0.0, 1.0, False), "model_train_every": (1, None, False), "rollout_every": (1, None, False),
    "rollout_batch": (1, None, False), "model_retain_epochs": (1, None, False), "epoch_length": (1, None, False),
    "heads": (1, None, False), "mask_prob": (0.0, 1.0, True), "noisy_tv_dims": (1, None, False),
    "width": (1, None, False), "height": (1, None, False), "frame_stack": (1, None, False),
    "subgoal_horizon": (1, None, False), "kl_weight": (0.0, None, False),
    "conv_layers": (1, None, False), "conv_channels": (1, None, False), "encoder_features": (1, None, False),
    "aux_weight": (0.0, None, False), "temperature": (0.0, None, True), "smoothing": (0.0, 1.0, False),
    "dim": (1, None, False), "channels": (1, None, False), "steps": (0, None, False), "every": (1, None, False),
    "skip": (0, None, False), "episode": (0, None, False), "refresh_every": (0, None, False),
    "refresh_steps": (1, None, False), "agent_episodes": (1, None, False), "subsample": (1, None, False),
    "episodes": (1, None, False), "max_attempts": (1, None, False), "noise": (0.0, None, False),
}

# The same rules for every element of a list field: a layer of width 0 or less is not a network.
ELEMENT_RANGES: dict[str, tuple] = {"hidden": (1, None, False), "vae_hidden": (1, None, False)}


def _range_error(key: str, value, low, high, low_open: bool) -> str | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if value != value:  # NaN
        return f"{key} must be a number, got nan"
    too_low = low is not None and (value <= low if low_open else value < low)
    if too_low or (high is not None and value > high):
        if low is not None and high is not None and not low_open:
            return f"{key} must be in [{low:g}, {high:g}], got {value}"
        lo = "" if low is None else (f"> {low:g}" if low_open else f">= {low:g}")
        hi = "" if high is None else f"<= {high:g}"
        return f"{key} must be {' and '.join(p for p in (lo, hi) if p)}, got {value}"
    return None


def check_ranges(obj, prefix: str = "") -> None:
    """Every numeric field in its range (RANGES), every element of a list field in ELEMENT_RANGES, and every
    learning rate (``lr``, ``*_lr``) > 0."""
    import dataclasses

    from lfd.errors import LfdError

    for f in dataclasses.fields(obj):
        value, key = getattr(obj, f.name), f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            check_ranges(value, key + ".")
            continue
        if isinstance(value, (list, tuple)) and f.name in ELEMENT_RANGES:
            for i, element in enumerate(value):
                message = _range_error(f"{key}[{i}]", element, *ELEMENT_RANGES[f.name])
                if message:
                    raise LfdError(message)
            continue
        rule = RANGES.get(f.name) or ((0.0, None, True) if f.name == "lr" or f.name.endswith("_lr") else None)
        message = rule and _range_error(key, value, *rule)
        if message:
            raise LfdError(message)


def undeclared_keys(node, prefix: str = "") -> list[str]:
    """Keys in a composed config that no schema declares (Hydra's ``+key=value`` adds them freely)."""
    import dataclasses

    from omegaconf import DictConfig, OmegaConf

    out = []
    schema = OmegaConf.get_type(node)
    declared = {f.name for f in dataclasses.fields(schema)} if dataclasses.is_dataclass(schema) else None
    for key in node.keys():
        if declared is not None and key not in declared:
            out.append(f"{prefix}{key}")
            continue
        child = node._get_node(key)
        if isinstance(child, DictConfig) and not child._is_missing() and not child._is_none():
            out.extend(undeclared_keys(child, f"{prefix}{key}."))
    return out


def typed(cfg) -> TrainConfig:
    """The composed config, validated once and converted once into the schema dataclasses.

    Everything after this reads plain dataclass attributes (no OmegaConf lookups in hot loops):
    an unknown key (also one added with ``+``), a missing value or a value out of range is a
    one-line error naming the key.
    """
    from omegaconf import OmegaConf

    from lfd.errors import LfdError

    unknown = undeclared_keys(cfg)
    if unknown:
        raise LfdError(f"unknown config key {unknown[0]}" + (f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else "")
                       + ": no schema declares it; `lfd train --cfg job` lists the valid keys")
    try:
        obj = OmegaConf.to_object(cfg)
    except Exception as exc:  # a ??? left unset, a failed interpolation, a wrong type
        key = getattr(exc, "full_key", "") or "?"
        hint = " (env=gym needs env.id=..., e.g. env.id=Pendulum-v1)" if key.startswith("env") else ""
        raise LfdError(f"{key}: {str(exc).splitlines()[0]}{hint}") from None
    check_ranges(obj)
    check_choices(obj)
    return obj


# Words the code reads only where they matter (a sweep's objective at its end, a sampler's priority when it
# is built), checked when the config is typed: trainer.objective=nope, logger.live=nope ran silently.
CHOICES: dict[str, tuple[str, ...]] = {
    "logger.live": ("auto", "rich", "plain"),
    "logger.wandb.mode": ("disabled", "offline", "online"),  # as wandb.init takes it
    "trainer.objective": ("return", "success"),
    "algo.replay.per_demo_priority": ("ddpgfd", "dqfd"),
}


def check_choices(cfg: TrainConfig) -> None:
    """Each key of CHOICES the config has holds one of its words."""
    from lfd.errors import one_of

    for key, words in CHOICES.items():
        node = cfg
        for part in key.split("."):
            node = getattr(node, part, None)
        if node is not None and node not in words:
            raise one_of(key, node, words)


def from_saved(saved: dict | Any, strict: bool = True) -> TrainConfig:
    """A typed config from a run's saved config.yaml (or a checkpoint's meta), by its algo and reward
    names. ``strict=False`` drops keys this lfd no longer declares (a checkpoint from an older lfd)."""
    from omegaconf import OmegaConf

    from lfd.errors import LfdError
    from lfd.registry import lookup

    data = OmegaConf.to_container(saved, resolve=True) if OmegaConf.is_config(saved) else dict(saved)
    base = OmegaConf.structured(TrainConfig)
    algo_name = data.get("algo", {}).get("name", "?")
    reward_name = data.get("reward", {}).get("name", "task")
    if reward_name not in REWARD_SCHEMAS:
        raise LfdError(f"saved config: unknown reward '{reward_name}'")
    dynamics_name = (data.get("dynamics") or {}).get("name", "none")  # none: a run from before the group
    if isinstance(dynamics_name, bool):  # an unquoted `name: true` read back by YAML
        dynamics_name = "true" if dynamics_name else "false"
    if dynamics_name not in DYNAMICS_SCHEMAS:
        raise LfdError(f"saved config: unknown dynamics '{dynamics_name}'")
    base.algo = OmegaConf.structured(lookup(algo_name).schema)
    base.reward = OmegaConf.structured(REWARD_SCHEMAS[reward_name])
    base.dynamics = OmegaConf.structured(DYNAMICS_SCHEMAS[dynamics_name])
    for name, schema in (("env", EnvConfig), ("model", ModelConfig), ("randomisation", RandomisationConfig)):
        base[name] = OmegaConf.structured(schema)  # the groups' schemas, so _prune can see their keys
    if not strict:
        data = _prune(data, base)
    try:
        return typed(OmegaConf.merge(base, data))
    except LfdError:
        raise
    except Exception as exc:  # omegaconf: a key the schema lacks, a wrong type
        raise LfdError(f"saved config: {str(exc).splitlines()[0]}") from None


def _prune(data: dict, node) -> dict:
    """``data`` without the keys the structured ``node`` does not declare, recursively through
    nested schemas (free-form dicts such as env.kwargs are kept whole)."""
    from omegaconf import DictConfig

    out = {}
    for key, value in data.items():
        if key not in node.keys():
            continue
        child = node._get_node(key)
        is_schema = (isinstance(child, DictConfig) and not child._is_missing()
                     and child._metadata.object_type not in (dict, None))
        out[key] = _prune(value, child) if isinstance(value, dict) and is_schema else value
    return out


def as_dict(cfg) -> dict:
    """A typed config as plain containers (for config.yaml, checkpoints' meta and loggers)."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)


def conf_dir():
    """conf/ beside lfd/ in a checkout (and editable installs); lfd/conf inside an installed wheel."""
    from pathlib import Path

    package = Path(__file__).resolve().parent
    checkout = package.parent / "conf"
    return checkout if (checkout / "train.yaml").is_file() else package / "conf"


def register_schemas() -> None:
    """Put the schemas in Hydra's ConfigStore, where conf/*.yaml find them by their defaults."""
    cs = ConfigStore.instance()
    cs.store(name="train_schema", node=TrainConfig)
    cs.store(name="collect_schema", node=CollectConfig)
    for name, schema in ALGO_SCHEMAS.items():
        cs.store(group="schema/algo", name=name, node=schema)
    cs.store(group="schema/env", name="env", node=EnvConfig)
    cs.store(group="schema/model", name="mlp", node=ModelConfig)
    for name, schema in REWARD_SCHEMAS.items():
        cs.store(group="schema/reward", name=name, node=schema)
    cs.store(group="schema/randomisation", name="none", node=RandomisationConfig)
    for name, schema in DYNAMICS_SCHEMAS.items():
        cs.store(group="schema/dynamics", name=name, node=schema)
    cs.store(group="schema/logger", name="logger", node=LoggerConfig)
