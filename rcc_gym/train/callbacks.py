"""SB3 callbacks: count constraint violations during training, and evaluate with costs."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from rcc_gym.envs import COST_KINDS
from rcc_gym.evaluation import control_steps, count_costs, evaluate_policy_with_costs


class ViolationCounter(BaseCallback):
    """Count, over every training step of every env, the steps that broke each limit.

    Reads ``self.locals["infos"]`` (one info per env of the ``VecEnv``) after
    each ``env.step``, so it sees what the env executed, including the random
    warm-up actions of off-policy algorithms; behind :class:`~rcc_gym.wrappers.ActionRepeat`
    it counts every control period of the held action. The running totals are in
    :attr:`counts` (by kind, see :data:`rcc_gym.envs.COST_KINDS`),
    :attr:`violating_steps` (steps with any violation) and :attr:`steps`; they
    are logged to TensorBoard as ``violations_train/<kind>`` at each rollout end.
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.counts: dict[str, int] = dict.fromkeys(COST_KINDS, 0)
        self.violating_steps = 0
        self.steps = 0

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            count_costs(self.counts, info)
            periods, bad = control_steps(info)
            self.violating_steps += bad
            self.steps += periods
        return True

    def _on_rollout_end(self) -> None:
        for kind, n in self.counts.items():
            self.logger.record(f"violations_train/{kind}", n)
        self.logger.record("violations_train/any", self.violating_steps)

    def snapshot(self) -> dict[str, Any]:
        """The totals so far, as plain JSON-able values."""
        return {"counts": dict(self.counts), "violating_steps": self.violating_steps, "steps": self.steps}


class CostEvalCallback(BaseCallback):
    """Every ``eval_freq`` training timesteps, evaluate with :func:`~rcc_gym.evaluation.evaluate_policy_with_costs`.

    Each evaluation is logged to TensorBoard (``eval/success_rate``,
    ``eval/mean_final_distance``, ``eval/mean_return``,
    ``violations_eval/<kind>``) and appended as one JSON line to
    ``log_path`` with the cumulative training violations of ``counter`` at that
    time. The model with the best (success rate, -final distance) so far is
    saved to ``best_model_path``.

    Args:
        env_id: the env id to evaluate on.
        env_kwargs: ``gym.make`` options, the same as training.
        eval_freq: evaluation period [timesteps summed over all envs]; evaluates at the start too.
        n_eval_episodes: episodes per evaluation.
        seed: seed of the first evaluation episode (the same episodes every time).
        log_path: the ``evaluations.jsonl`` file.
        counter: the training :class:`ViolationCounter`, or ``None``.
        best_model_path: where to save the best model (no ``.zip``), or ``None``.
        record: constant fields written in every line (env, algo, filter, seed).
        action_repeat: control periods per action, as in training.
    """

    def __init__(
        self,
        env_id: str,
        env_kwargs: dict[str, Any],
        eval_freq: int,
        n_eval_episodes: int,
        seed: int,
        log_path: str | Path,
        counter: ViolationCounter | None = None,
        best_model_path: str | Path | None = None,
        record: dict[str, Any] | None = None,
        action_repeat: int = 1,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.env_id, self.env_kwargs = env_id, dict(env_kwargs)
        self.action_repeat = int(action_repeat)
        self.eval_freq, self.n_eval_episodes, self.seed = int(eval_freq), int(n_eval_episodes), int(seed)
        self.log_path = Path(log_path)
        self.counter = counter
        self.best_model_path = None if best_model_path is None else Path(best_model_path)
        self.record = dict(record or {})
        self.best_key: tuple[float, float] | None = None
        self.last_result: dict[str, Any] | None = None
        self._next_eval = 0
        self._t0 = time.perf_counter()

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()
        self._next_eval = self.num_timesteps
        self._maybe_evaluate()

    def _on_step(self) -> bool:
        self._maybe_evaluate()
        return True

    def _maybe_evaluate(self) -> None:
        if self.num_timesteps >= self._next_eval:
            self.evaluate()
            while self._next_eval <= self.num_timesteps:
                self._next_eval += self.eval_freq

    def evaluate(self, final: bool = False, episodes: int | None = None) -> dict[str, Any]:
        """Evaluate now, log and append one line; returns the evaluation result.

        Args:
            final: mark the line as the final evaluation (it does not compete for the best model).
            episodes: episodes of this evaluation; ``n_eval_episodes`` by default.
        """
        episodes = self.n_eval_episodes if episodes is None else episodes
        result = evaluate_policy_with_costs(
            self.model,
            self.env_id,
            episodes,
            self.seed,
            deterministic=True,
            action_repeat=self.action_repeat,
            **self.env_kwargs,
        )
        line = {
            **self.record,
            "timesteps": int(self.num_timesteps),
            "wall_clock_s": round(time.perf_counter() - self._t0, 3),
            "final": final,
            **{k: result[k] for k in ("episodes", "success_rate", "mean_final_distance", "mean_return")},
            "violations_eval": result["violations"],
        }
        if self.counter is not None:
            line["violations_train"] = dict(self.counter.counts)
            line["violating_steps_train"] = self.counter.violating_steps
        self.logger.record("eval/success_rate", result["success_rate"])
        self.logger.record("eval/mean_final_distance", result["mean_final_distance"])
        self.logger.record("eval/mean_return", result["mean_return"])
        for kind, n in result["violations"].items():
            self.logger.record(f"violations_eval/{kind}", n)
        self.logger.dump(self.num_timesteps)
        with self.log_path.open("a") as fh:
            fh.write(json.dumps(line) + "\n")
        key = (result["success_rate"], -result["mean_final_distance"])
        if not final and self.best_model_path is not None and (self.best_key is None or key > self.best_key):
            self.best_key = key
            self.model.save(self.best_model_path)
        if self.verbose:
            print(
                f"eval @ {self.num_timesteps}: success {result['success_rate']:.2f}, "
                f"distance {result['mean_final_distance']:.3f} m, violations {result['violations']}"
            )
        self.last_result = {**result, "timesteps": int(self.num_timesteps)}
        return self.last_result
