r"""Train a simulated user of the 3D mouse with stable-baselines3 (PPO by default, or SAC).

    # ideal sensor, the person's body and eyes, 60 Hz with a decision every 50 ms: 1M decisions,
    # 8 envs, stopped at 1800 CPU s at the latest (measured: 1M in 882 CPU s, 95% success; README)
    python scripts/train_user.py --out out/ppo_human
    # fine-tune a model through the real tracker
    python scripts/train_user.py --out out/ppo_tracker --sensor tracker --resume out/ppo_human/model.zip \
        --n-envs 2 --vec-env subproc --total-timesteps 60000 --learning-rate 1e-4 --eval-freq 20000 \
        --eval-episodes 5 --checkpoint-freq 20000 --final-episodes 20
    # continue after an interruption (its message prints the command); evaluate only
    python scripts/train_user.py --out out/ppo_ideal --resume out/ppo_ideal --total-timesteps 100000
    python scripts/train_user.py --out out/ppo_ideal_eval --sensor tracker --resume out/ppo_ideal --total-timesteps 0

Reads top to bottom: arguments -> envs (Monitor, optional VecNormalize) -> model (new or
resumed) -> callbacks (periodic evaluation with the pointing success rate, checkpoints,
progress bar, the reward warm-up) -> learn -> save -> final evaluation. The reward is the env's
own (``info["reward_terms"]``); the task is `agents.learned.LEARNING_TASK` (the default pointing
conditions, fewer trials an episode, closing reward, dear misses after `RewardWarmup`) unless
--trials-per-episode or --closing-weight say otherwise.

Writes under --out (required): model.zip (+ vecnormalize.pkl: the observation normaliser, loaded with
the model by ``agents.learned.LearnedUser.load``), eval.json (final success rate = hits /
trials, and the evaluation history), args.json, progress.csv (SB3's logger), monitor/ (one
Monitor CSV per env, with per-episode hits and trials), eval/evaluations.npz, best/ (best
model by evaluation reward), checkpoints/ (every --checkpoint-freq steps, normaliser
included). Interrupted (Ctrl-C or SIGTERM), it saves a checkpoint first and prints the
command that resumes it.
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import importlib.util
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import LinearSchedule, set_random_seed
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from tqdm import tqdm

from agents.learned import (
    ALGOS,
    LEARNING_TASK,
    TRACKER_SAFE_SPEED,
    CpuBudget,
    LearnedUser,
    LearnedUserConfig,
    RewardWarmup,
    TrialEvalCallback,
    attach_view,
    cpu_seconds,
    make_env,
    make_vec_env,
    vecnormalize_path,
)
from agents.motor import HumanBody
from agents.rollout import rollout
from digiteyes_env import ENV_IDS
from digiteyes_env.cli import (
    env_id,
    field_docs,
    is_interrupt,
    mapping_preset,
    non_negative,
    out_dir,
    output_folder,
    positive,
)
from digiteyes_env.envs import HAND_SHAPES
from digiteyes_env.interface import MAPPING_PRESETS


@dataclass
class Args:
    out: str
    """Output folder (model, logs, checkpoints, eval.json); created, or continued if it exists."""
    algo: str = "ppo"
    """RL algorithm: "ppo" (on-policy, fast in wall time here) or "sac" (off-policy)."""
    env: str = "DigitEyes/Pointing-v0"
    """Gymnasium id of the env to train on."""
    sensor: str = "ideal"
    """Hand sensor: "ideal" (true state, ~6000 steps/s) or "tracker" (rendered images + DigitEyes, ~250 steps/s)."""
    mapping: str = "plain"
    """Interface mapping preset (digiteyes_env.interface.MAPPING_PRESETS)."""
    hands: str = "nominal"
    """The user's hand: "nominal" (the preset the tracker assumes) or "population" (a new
    ANSUR II hand every episode, calibrated at reset)."""
    trials_per_episode: int = LEARNING_TASK.trials_per_episode
    """Pointing trials per training episode (the task's other settings are LEARNING_TASK's)."""
    warmup_decisions: int = 100_000
    """Decisions trained first with a miss or timeout costing what a hit earns
    (agents.learned.WARMUP_TASK, RewardWarmup), then with LEARNING_TASK's dearer misses; 0: none."""
    closing_weight: float = LEARNING_TASK.closing_weight
    """Reward per e-fold of closing on the target (tasks.PointingConfig.closing_weight; 0: the task's
    metric progress only)."""
    closing_floor: float = LEARNING_TASK.closing_floor
    """Distance to the target centre, in target radii, below which closing pays no more
    (tasks.PointingConfig.closing_floor)."""
    total_timesteps: int = 1_000_000
    """Policy decisions (SB3 timesteps; each --action-repeat env steps) to train in this run
    (--resume: on top of the resumed model's; 0 with --resume: evaluate only)."""
    n_envs: int = 8
    """Parallel training envs."""
    vec_env: str = "dummy"
    """"dummy" (all envs in this process: best for the fast ideal sensor) or "subproc" (one process per env)."""
    seed: int = 1
    """Seed of the envs, the model and torch."""
    eval_freq: int = 50_000
    """Evaluate every this many env steps (all envs together); 0: never during training."""
    eval_episodes: int = 10
    """Episodes per periodic evaluation."""
    final_episodes: int = 30
    """Episodes of the final evaluation of the saved model (written to eval.json)."""
    checkpoint_freq: int = 100_000
    """Save a checkpoint every this many env steps (all envs together); 0: never."""
    resume: str | None = None
    """Continue from a saved model: a .zip (model.zip or a checkpoint; its normaliser beside it is
    loaded too) or a run folder (its latest checkpoint, else its model.zip). With another --sensor
    this fine-tunes, e.g. an ideal-sensor model on the tracker."""
    relative_target: bool = True
    """Give the policy the target relative to the cursor and distance / radius (agents.learned.LearnedUserConfig)."""
    offset_in_radii: bool = True
    """With --relative-target, also the offset in target radii (agents.learned.LearnedUserConfig)."""
    tracker_speeds: bool = False
    """Cap the policy's hand speeds at TRACKER_SAFE_SPEED (what the tracker follows at 10 Hz); default: the
    env's physiological ceilings."""
    body: bool = True
    """Give the user the person's body and eyes (agents.motor.HumanBody: force noise, tremor, 100 ms
    visual delay), the human user's (agents.human)."""
    click: bool = True
    """The policy's thumb channel triggers a ballistic click (agents.learned.LearnedUserConfig.click)."""
    proprioception: bool = False
    """Let the policy read the hand's exact joint states (agents.learned.LearnedUserConfig.proprioception;
    default: no, it sees the delayed display and its own recent commands)."""
    efference_copy: int = 6
    """Past decisions the policy gets among its inputs (agents.learned.LearnedUserConfig.efference_copy)."""
    action_power: float = 2.0
    """Policy output a -> sign(a)|a|^p of the peak speed (agents.learned.LearnedUserConfig.action_power)."""
    action_repeat: int = 3
    """Env steps each decision is held for (agents.learned.LearnedUserConfig.action_repeat): 3 at 60 Hz, 50 ms."""
    train_lag_max: float = 0.0
    """Train with each episode's processing delay drawn uniformly from [0, this] s
    (agents.learned.EpisodeLag: people adapt to lag, MacKenzie & Ware 1993); the policy is not
    told it; evaluation keeps the env's delay. 0: the env's delay throughout."""
    cpu_budget: float = 1800.0
    """Stop training once this process and its children have used this many CPU seconds
    (resource.getrusage; 1800 = 15 min on 2 cores); 0: no budget."""
    continuing: bool = True
    """Train on episodes that end as truncations (agents.learned.Continuing: the learner bootstraps
    across an episode's end, which the policy cannot foresee)."""
    normalize: bool = True
    """Wrap the envs in VecNormalize (running mean/std of observations and of returns)."""
    learning_rate: float = 3e-4
    """Adam learning rate (also applied to a resumed model)."""
    n_steps: int = 128
    """PPO: steps per env per rollout (rollout = n_steps * n_envs)."""
    batch_size: int = 256
    """Minibatch size (PPO and SAC)."""
    n_epochs: int = 10
    """PPO: optimisation epochs per rollout."""
    gamma: float = 0.99
    """Discount factor per decision (50 ms at the default rate and action repeat: 0.82 per second)."""
    gae_lambda: float = 0.95
    """PPO: GAE lambda."""
    clip_range: float = 0.2
    """PPO: clipping of the probability ratio."""
    ent_coef: float = 0.0
    """PPO: entropy bonus coefficient."""
    target_kl: float = 0.03
    """PPO: stop a rollout's epochs early once the policy moved this far (approximate KL); 0: never."""
    anneal_lr: bool = True
    """Decay the learning rate linearly from --learning-rate to 0 over --total-timesteps (new models only)."""
    log_std_init: float = -2.5
    """Initial log std of the Gaussian policy (new models only): e^-2.5 = 0.08, through the
    squared command (--action-power 2) ~7 mm/s of palm at rest and more in motion (-2.0: 1.8 cm/s,
    and a measured run ended at 74 per cent success instead of 86, both without the offset in radii):
    exploration on the scale of a person's reaches here (0.05-0.3 m/s), not of the ceiling, and still
    enough for a click inside a 1 cm target to succeed now and then."""
    click_log_std_init: float = -1.0
    """PPO: initial log std of the thumb's click trigger (new models only): e^-1 = 0.37 against the
    trigger 0.5, a click about one decision in ten."""
    net_arch: str = "256,256"
    """Hidden layer sizes of policy and value networks, comma-separated (new models only)."""
    buffer_size: int = 300_000
    """SAC: replay buffer size."""
    learning_starts: int = 5_000
    """SAC: random steps before learning starts."""
    control_hz: float = 60.0
    """Control (env step) and display rate of the env (Hz); the policy decides every
    --action-repeat steps."""
    camera_hz: float = 10.0
    """Camera rate of the env (Hz; the paper's 10 by default)."""
    processing_delay: float = 0.0
    """Sensor latency of the env (s): every estimate acts at capture + this (a user trained under lag)."""
    threads: int = 1
    """Torch CPU threads (the machine is shared: keep it small)."""
    progress: bool = True
    """Show a tqdm progress bar."""
    verbose: int = 1
    """SB3 verbosity: 0 silent, 1 training and evaluation summaries."""


NUMBER_RANGES: dict[str, tuple[Callable[[float], bool], str]] = {
    **{name: (lambda x: x >= 1, "an integer >= 1") for name in (
        "trials_per_episode", "action_repeat", "n_steps", "batch_size", "n_epochs", "buffer_size", "threads")},
    **{name: (lambda x: x >= 0, "an integer >= 0") for name in (
        "seed", "warmup_decisions", "eval_freq", "checkpoint_freq", "efference_copy", "learning_starts", "verbose")},
    **{name: (lambda x: x > 0, "a finite number > 0") for name in (
        "learning_rate", "action_power", "clip_range", "closing_floor")},
    **{name: (lambda x: x >= 0, "a finite number >= 0") for name in (
        "closing_weight", "train_lag_max", "cpu_budget", "ent_coef", "target_kl")},
    "gamma": (lambda x: 0 < x <= 1, "within (0, 1]"),
    "gae_lambda": (lambda x: 0 <= x <= 1, "within [0, 1]"),
    "log_std_init": (lambda x: True, "a finite number"),
    "click_log_std_init": (lambda x: True, "a finite number"),
}
"""The numeric options' ranges (the rest are checked above): a NaN gamma or learning rate would
train to NaN, a zero thread count or a negative learning rate failed in torch or SB3 after
args.json was written."""


# ---------------------------------------------------------------------- command line from the dataclass
def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    docs = field_docs(Args)  # raises if a field has no docstring: every option is explained
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        default = f.default
        help_text = docs.get(f.name, "") + f" (default: {default})"
        if f.name == "out":  # required, like every script's --out; kept a str so args.json can hold it
            parser.add_argument(flag, type=lambda value: str(out_dir(value)), required=True, metavar="DIR",
                                help=docs["out"])
        elif f.name == "env":
            parser.add_argument(flag, type=env_id, default=default, metavar="ID",
                                help=f"{docs['env'].rstrip('.')}: {', '.join(ENV_IDS)} (default: {default})")
        elif f.name == "mapping":
            parser.add_argument(flag, type=mapping_preset, default=default, metavar="NAME",
                                help=f"{docs['mapping'].rstrip('.')}: {', '.join(MAPPING_PRESETS)} "
                                     f"(default: {default})")
        elif isinstance(default, bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=help_text)
        elif f.name == "resume":
            parser.add_argument(flag, type=str, default=None, metavar="PATH", help=help_text)
        elif f.name in ("control_hz", "camera_hz"):  # refused here, not by the env after args.json is written
            parser.add_argument(flag, type=positive, default=default, metavar="HZ", help=help_text)
        elif f.name == "processing_delay":
            parser.add_argument(flag, type=non_negative, default=default, metavar="S", help=help_text)
        else:
            choices = {"algo": sorted(ALGOS), "sensor": ["ideal", "tracker"], "vec_env": ["dummy", "subproc"],
                       "hands": list(HAND_SHAPES)}
            parser.add_argument(flag, type=type(default), default=default, choices=choices.get(f.name), help=help_text)
    args = Args(**vars(parser.parse_args(argv)))
    if args.total_timesteps < 0 or args.n_envs < 1 or args.eval_episodes < 1 or args.final_episodes < 0:
        parser.error("--n-envs and --eval-episodes must be >= 1, --total-timesteps and --final-episodes >= 0")
    for name, (allowed, expected) in NUMBER_RANGES.items():  # here, not from torch or SB3 after args.json
        value = getattr(args, name)
        if not (math.isfinite(value) and allowed(value)):
            parser.error(f"--{name.replace('_', '-')} must be {expected}, got {value!r}")
    if not all(part.strip().isdigit() and int(part) > 0 for part in args.net_arch.split(",")):
        parser.error(f"--net-arch must be comma-separated layer sizes (integers > 0), got {args.net_arch!r}")
    if args.total_timesteps == 0 and args.resume is None:
        parser.error("--total-timesteps 0 (evaluate only) needs --resume PATH")
    if args.resume is not None:
        try:
            resolve_resume(args.resume)
        except FileNotFoundError as err:
            parser.error(str(err))
    return args


def resolve_resume(path: str) -> Path:
    """The .zip to resume from: the path itself, or in a run folder the newest of its
    checkpoints and its model.zip (an interrupted run has no model.zip; a finished one's is newest)."""
    p = Path(path)
    if p.is_file():
        return p
    if p.is_dir():
        candidates = list((p / "checkpoints").glob("rl_model_*_steps.zip")) + list(p.glob("model.zip"))
        if candidates:
            return max(candidates, key=lambda c: c.stat().st_mtime)
    raise FileNotFoundError(f"--resume {path}: no model .zip there (give a model.zip, a checkpoint or a run folder)")


class TqdmCallback(BaseCallback):
    """A tqdm progress bar over the env steps of this run (SB3's own needs `rich`, not installed)."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total
        self.bar: tqdm | None = None

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, unit="step", dynamic_ncols=True, mininterval=2.0)

    def _on_step(self) -> bool:
        assert self.bar is not None
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


class SaveNormalizerOnBest(BaseCallback):
    """Called by EvalCallback on a new best model: saves the normaliser beside best/best_model.zip."""

    def __init__(self, best_dir: Path) -> None:
        super().__init__()
        self.best_dir = best_dir

    def _on_step(self) -> bool:
        normalizer = self.model.get_vec_normalize_env()
        if normalizer is not None:
            normalizer.save(str(vecnormalize_path(self.best_dir / "best_model.zip")))
        return True


def save_checkpoint(model, out: Path) -> Path:
    """A checkpoint now, named as CheckpointCallback names them (normaliser beside it)."""
    path = out / "checkpoints" / f"rl_model_{model.num_timesteps}_steps.zip"
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(path))
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        normalizer.save(str(vecnormalize_path(path)))
    return path


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with output_folder(Path(args.out)) as out:
        return train(args, out)


def train(args: Args, out: Path) -> int:
    """The run of `main`: train, save, evaluate, everything written under `out`; the exit status."""
    cpu_start = cpu_seconds()  # training's CPU time: envs, model, learning and its evaluations
    (out / "args.json").write_text(json.dumps(dataclasses.asdict(args), indent=2))

    # -- seeding and threads (the machine is shared)
    torch.set_num_threads(args.threads)
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    set_random_seed(args.seed)

    # -- envs: the env's own reward; Monitor (episode stats, hits, trials) inside every env; the
    #    policy sees and moves through the user's view (relative target, tracker-safe speeds)
    task = dataclasses.replace(LEARNING_TASK, trials_per_episode=args.trials_per_episode,
                               closing_weight=args.closing_weight, closing_floor=args.closing_floor) \
        if "Pointing" in args.env else None  # other envs: their default task config
    env_kwargs = dict(sensor=args.sensor, task=task, mapping=args.mapping, control_hz=args.control_hz,
                      camera_hz=args.camera_hz, processing_delay=args.processing_delay, hand_shape=args.hands,
                      body=HumanBody() if args.body else None)
    user_config = LearnedUserConfig(relative_target=args.relative_target, click=args.click,
                                    proprioception=args.proprioception, efference_copy=args.efference_copy,
                                    action_repeat=args.action_repeat, action_power=args.action_power,
                                    offset_in_radii=args.offset_in_radii,
                                    **({"max_speed": tuple(TRACKER_SAFE_SPEED.items())} if args.tracker_speeds
                                       else {}))
    train_env: VecEnv = make_vec_env(args.env, args.n_envs, seed=args.seed, vec_env=args.vec_env,
                                     monitor_dir=str(out / "monitor"), user=user_config,
                                     continuing=args.continuing,
                                     delay_range=(0.0, args.train_lag_max) if args.train_lag_max > 0 else None,
                                     **env_kwargs)
    eval_env: VecEnv = make_vec_env(args.env, 1, seed=args.seed + 10_000, user=user_config, **env_kwargs)
    resume = resolve_resume(args.resume) if args.resume else None
    if args.normalize:
        saved = vecnormalize_path(resume) if resume is not None else None
        if saved is not None and saved.is_file():
            train_env = VecNormalize.load(str(saved), train_env)  # continue the running statistics
            train_env.training, train_env.norm_reward = True, True
        else:
            train_env = VecNormalize(train_env, norm_obs=True, norm_reward=True, gamma=args.gamma)
        eval_env = VecNormalize(eval_env, norm_obs=True, norm_reward=False, training=False)

    # -- model: new, or resumed (a checkpoint, or a model trained with another sensor)
    algo = ALGOS[args.algo]
    if resume is not None:
        overrides: dict = {"learning_rate": args.learning_rate, "batch_size": args.batch_size}
        if args.algo == "ppo":
            overrides |= {"n_steps": args.n_steps, "n_epochs": args.n_epochs}
        model = algo.load(str(resume), env=train_env, device="cpu", custom_objects=overrides)
        print(f"resumed {resume} at {model.num_timesteps} steps")
    else:
        policy_kwargs = dict(net_arch=[int(n) for n in args.net_arch.split(",")], log_std_init=args.log_std_init)
        learning_rate = LinearSchedule(args.learning_rate, 0.0, 1.0) if args.anneal_lr else args.learning_rate
        if args.algo == "ppo":
            model = algo("MlpPolicy", train_env, learning_rate=learning_rate, n_steps=args.n_steps,
                         batch_size=args.batch_size, n_epochs=args.n_epochs, gamma=args.gamma,
                         gae_lambda=args.gae_lambda, clip_range=args.clip_range, ent_coef=args.ent_coef,
                         target_kl=args.target_kl or None, policy_kwargs=policy_kwargs, seed=args.seed,
                         device="cpu", verbose=args.verbose)
        else:
            model = algo("MlpPolicy", train_env, learning_rate=learning_rate, buffer_size=args.buffer_size,
                         learning_starts=args.learning_starts, batch_size=args.batch_size, gamma=args.gamma,
                         policy_kwargs=policy_kwargs, seed=args.seed, device="cpu", verbose=args.verbose)
    view = train_env.get_attr("view", [0])[0]
    attach_view(model, view)  # saved in every zip: LearnedUser applies it
    if resume is None and args.algo == "ppo" and view.click is not None:
        # The thumb channel is a trigger, not a speed: it explores on its own scale.
        with torch.no_grad():
            model.policy.log_std[int(view.click["action_index"])] = args.click_log_std_init
    formats = ["stdout", "csv"] if args.verbose else ["csv"]
    if importlib.util.find_spec("tensorboard") is not None:
        formats.append("tensorboard")
    model.set_logger(configure(str(out), formats))

    # -- callbacks: evaluation (success rate = hits / trials), checkpoints, progress bar
    evaluation = TrialEvalCallback(
        eval_env, n_eval_episodes=args.eval_episodes, eval_freq=max(args.eval_freq // args.n_envs, 1)
        if args.eval_freq > 0 else 0, log_path=str(out / "eval"), best_model_save_path=str(out / "best"),
        callback_on_new_best=SaveNormalizerOnBest(out / "best"), deterministic=True, verbose=args.verbose)
    callbacks: list[BaseCallback] = [evaluation]
    if args.warmup_decisions > 0 and task is not None:
        callbacks.insert(0, RewardWarmup(args.warmup_decisions, task, eval_env))
    if args.checkpoint_freq > 0:
        callbacks.append(CheckpointCallback(max(args.checkpoint_freq // args.n_envs, 1), str(out / "checkpoints"),
                                            save_vecnormalize=args.normalize))
    if args.progress:
        callbacks.append(TqdmCallback(args.total_timesteps))
    budget = CpuBudget(args.cpu_budget, cpu_start) if args.cpu_budget > 0 else None
    if budget is not None:
        callbacks.append(budget)

    # -- learn; an interruption (Ctrl-C, SIGTERM) leaves a checkpoint to resume from
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    start_steps, start = model.num_timesteps, time.perf_counter()
    try:
        if args.total_timesteps > 0:
            model.learn(args.total_timesteps, callback=CallbackList(callbacks), reset_num_timesteps=resume is None)
    except (KeyboardInterrupt, ctypes.ArgumentError) as error:
        if not is_interrupt(error):
            raise
        path = save_checkpoint(model, out)
        done = model.num_timesteps - start_steps
        print(f"\ninterrupted after {done} steps; checkpoint {path}\nresume: python scripts/train_user.py "
              f"--out {out} --sensor {args.sensor} --resume {out} --total-timesteps {args.total_timesteps - done} "
              "(and this run's other options)",
              file=sys.stderr)
        train_env.close()
        eval_env.close()
        return 130
    train_seconds = time.perf_counter() - start
    process_cpu = cpu_seconds()  # imports included
    train_cpu = process_cpu - cpu_start

    # -- save: the model and its normaliser, as LearnedUser.load reads them
    normalizer = model.get_vec_normalize_env()
    LearnedUser(model, normalizer).save(out / "model.zip")
    train_env.close()
    eval_env.close()

    # -- final evaluation of the saved model, through the User protocol like every other script
    env = make_env(args.env, seed=args.seed + 20_000, **env_kwargs)()
    user = LearnedUser.load(out / "model.zip", env=env)
    seeds = range(args.seed + 20_000, args.seed + 20_000 + args.final_episodes)
    result = rollout(env, user, seeds).as_dict() if args.final_episodes else {}
    env.close()
    report = {
        "success_rate": result.get("success_rate", float("nan")),
        "n_trials": result.get("n_trials", 0),
        "n_hits": result.get("n_hits", 0),
        "mean_episode_reward": float(np.mean(result["episode_rewards"])) if result else float("nan"),
        "final_episodes": args.final_episodes,
        "timesteps": int(model.num_timesteps),
        "timesteps_this_run": int(model.num_timesteps - start_steps),
        "train_seconds": train_seconds,
        "train_cpu_seconds": train_cpu,
        "process_cpu_seconds": process_cpu,
        "env_steps": int(model.num_timesteps) * args.action_repeat,
        "decision_interval_s": args.action_repeat / args.control_hz,  # the documented action repeat
        "cpu_budget_stopped": bool(budget is not None and budget.stopped),
        "resumed_from": str(resume) if resume is not None else None,
        "eval_history": evaluation.history,
        "args": dataclasses.asdict(args),
    }
    (out / "eval.json").write_text(json.dumps(report, indent=2))
    print(f"success rate {report['success_rate']:.3f} ({report['n_hits']}/{report['n_trials']} trials) "
          f"after {report['timesteps']} steps, {train_seconds:.0f} s ({train_cpu:.0f} CPU s) of training; "
          f"wrote {out / 'model.zip'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
