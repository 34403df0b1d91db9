"""``rdino evaluate``: reward quality of a model on a separately collected dataset (paper, "Results").

Scores come from the feature cache (the head alone runs here; the encoder ran once in ``rdino embed``). Every
model number stands beside trivial baselines on the same pairs (policy kind, step index, both), because on a
single task those alone reach ~0.8 pairwise accuracy: the smallest |dr| bins and random-trajectory Kendall tau
are the informative figures and the report leads with them.

Outputs in ``out``: ``report.json``, ``report.md``, PNG plots and the fitted calibrators as ``calibration.json``
(used by ``RewardModel.preference_probability``; ``save_calibration`` also writes it into the model directory,
and ``weights.publish`` ships it). Paths in these files are relative to ``out``, never absolute.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from rewarding_dino_gym.collect.dataset import Dataset, run_relative
from rewarding_dino_gym.common.defaults import DEFAULT_TAU
from rewarding_dino_gym.evaluation.metrics import (
    Calibrator,
    expected_calibration_error,
    pairwise_accuracy,
    sample_pairs,
    stratified_accuracy,
)
from rewarding_dino_gym.evaluation.report import write_plots, write_report
from rewarding_dino_gym.evaluation.trajectory import (  # noqa: F401  (re-exported: evaluate was their home)
    BASELINES,
    KIND_RANK,
    baseline_scores,
    expert_vocs,
    mean_or_none,
    policy_states,
    trajectory_taus,
)
from rewarding_dino_gym.features.embed import EmbedConfig, FeatureCache, embed
from rewarding_dino_gym.hub.resolve import head_repo
from rewarding_dino_gym.model.precision import Precision, cache_precision, check_cache_precision, check_precision
from rewarding_dino_gym.model.reward_model import CALIBRATION_NAME, RewardModel


@dataclass
class EvalConfig:
    """What ``rdino evaluate`` evaluates.

    Attributes:
        model: model directory (save_pretrained format) or a hub repo pushed by rdino heads push.
        dataset: evaluation dataset (collected with another seed than training).
        out: report directory.
        features: the dataset's feature cache; made with the model's encoder when missing.
        pairs_per_task: random pairs per task for accuracy and calibration.
        best_config: pick the best camera configuration and prompt per task (as the paper does); the report says so.
        calibration_fraction: share of calibration pairs used to fit (the rest is the test split).
        seed: seeds the pair sampling and the calibration split.
        curves: trajectories per task drawn in the reward-curve plot.
        save_calibration: also write ``calibration.json`` into the model directory (always written to ``out``).
            Off by default: a shipped model directory has checksums that a write would break.
        precision: the evaluation set's embedding (:mod:`.precision`; ``auto``: int8 for the surrogate
            encoder on a CPU with the fast extra and no AMX, else bf16 where native, else fp32; an existing
            ``features`` cache is taken in its own precision). A named one (``fp32``, ``bf16``, ``int8``) refuses
            a cache of another. The head scores in float32 from the cache's float16 tokens, as deployed. The report
            records both.

    Raises:
        ValueError: an unknown precision.
    """

    model: Path
    dataset: Path
    out: Path
    features: Path | None = None
    pairs_per_task: int = 20_000
    best_config: bool = False
    calibration_fraction: float = 0.5
    seed: int = 0
    curves: int = 2
    save_calibration: bool = False
    precision: Precision = "auto"

    def __post_init__(self) -> None:
        check_precision(self.precision)
        self.model, self.dataset, self.out = Path(self.model), Path(self.dataset), Path(self.out)
        self.features = Path(self.features) if self.features else None


def ensure_features(config: EvalConfig, model: RewardModel, ds: Dataset) -> FeatureCache:
    """The evaluation set's feature cache for this model's encoder, embedded here with the model's encoder when
    missing (default ``<dataset>/features_<fingerprint>``: the cameras the head reads).

    Args:
        config: the evaluation's config (``features``, ``precision``).
        model: the model evaluated.
        ds: the evaluation dataset.

    Returns:
        The cache.

    Raises:
        ValueError: the dataset was rendered differently from the model's training data, or the cache was made
            with another encoder (fingerprint) or in another precision than a named one.
    """

    differ = model.config.render.pixels_match(ds.render)
    if differ:
        raise ValueError(f"{ds.root} was rendered differently from the model's training data (differs in {differ}: "
                         f"{ {k: getattr(ds.render, k) for k in differ} } vs "
                         f"{ {k: getattr(model.config.render, k) for k in differ} }); collect the evaluation set "
                         "with the model's render settings")
    path = config.features or ds.root / f"features_{model.config.encoder_fingerprint}"
    cams = [c for c in [model.config.render.gripper_camera, *(model.config.training.second_view_choices
                        or model.config.render.cameras[1:])] if c in ds.cameras]
    if (path / "cache.json").is_file():
        cache = FeatureCache(path)
        check_cache_precision(cache, config.precision)
    else:
        enc = model.image_encoder
        cache = embed(EmbedConfig(dataset=ds.root, out=path, encoder_weights=enc.weights, seed=enc.seed,
                                  encoder_name=enc.name, encoder_kwargs=enc.model_kwargs, cameras=tuple(cams),
                                  precision=config.precision),
                      encoder=enc)
    if cache.fingerprint != model.config.encoder_fingerprint:
        raise ValueError(f"feature cache {path} was made with encoder {cache.fingerprint}, the model needs "
                         f"{model.config.encoder_fingerprint}; pass another --features or let evaluate embed")
    return cache


def precision_section(cache: FeatureCache, model: RewardModel) -> dict[str, Any]:
    """The report's ``precision``: what the evaluation set's tokens were computed in, the head's (fp32), and what
    the head's training tokens were (``metadata.embedding_precision``; None for heads from before it).

    Args:
        cache: the evaluation set's cache.
        model: the model evaluated.

    Returns:
        ``{"embedding", "head", "training_embedding"}``, and ``encoder_path`` (the int8 backend's record) for an
        int8 cache.
    """
    out = {"embedding": cache_precision(cache.meta), "head": "fp32",
           "training_embedding": model.config.metadata.get("embedding_precision")}
    return {**out, "encoder_path": cache.meta["encoder_path"]} if cache.meta.get("encoder_path") else out


def score_rows(model: RewardModel, cache: FeatureCache, rows: np.ndarray, second: str, prompts: list[str],
               batch: int = 256) -> dict[str, np.ndarray]:
    """Scores of dataset rows under each prompt, from cached tokens (the head alone runs, float32, eval mode).

    Args:
        model: the model (its head and text encoder).
        cache: the evaluation set's feature cache.
        rows: dataset index rows (all in the cache).
        second: the camera of view slot 1 (slot 0 is the model's gripper camera).
        prompts: the goal texts.
        batch: rows per head pass.

    Returns:
        Prompt -> float32 scores ``(len(rows),)``.

    Raises:
        ValueError: rows that are not in the cache.
    """
    grip = model.config.render.gripper_camera
    goals = {p: model.goal_embedding(p) for p in prompts}
    out = {p: np.empty(len(rows), np.float32) for p in prompts}
    crow = cache.cache_rows(rows)
    model.head.eval()
    with torch.inference_mode():
        for i in range(0, len(rows), batch):
            r = crow[i : i + batch]
            # float16 to the device as it is: the head promotes it there (no host float32 copy)
            tok = torch.from_numpy(np.stack([cache.tokens[grip][r], cache.tokens[second][r]], 1)).to(model.device)
            for p in prompts:
                out[p][i : i + batch] = model.head(tok, goals[p]).float().cpu().numpy()
    return out


def evaluate_task(model: RewardModel, cache: FeatureCache, ds: Dataset, task: str, config: EvalConfig,
                  rng: np.random.Generator) -> dict[str, Any]:
    """One task's numbers: accuracy (model and baselines), taus, VOC, saved-policy states, prompt generalisation.

    Args:
        model: the model evaluated.
        cache: the evaluation set's feature cache.
        ds: the evaluation dataset.
        task: the task.
        config: the evaluation's config (``pairs_per_task``, ``best_config``).
        rng: the pair sampling's generator.

    Returns:
        The task's result as ``report.json`` lists it, plus ``_pairs`` and ``_curves`` (arrays for pooling and
        the plots, left out of the report).
    """

    ix = ds.index
    rows = ds.task_rows(task)
    rows = rows[np.isin(rows, cache.rows)]
    info = ds.task_spec(task)
    seconds = [c for c in (model.config.training.second_view_choices or model.config.render.cameras[1:])
               if c in cache.cameras]
    r = ix["reward_norm"][rows]
    a, b = sample_pairs(np.zeros(len(rows)), r, config.pairs_per_task, rng, oriented=True)
    scores = {cam: score_rows(model, cache, rows, cam, [*info.prompts, *info.held_out_prompts]) for cam in seconds}
    acc = {(cam, p): pairwise_accuracy(s[a], s[b], r[a], r[b]) for cam, d in scores.items() for p, s in d.items()}
    default_cam = model.config.render.cameras[1] if model.config.render.cameras[1] in seconds else seconds[0]
    if config.best_config:
        cam, prompt = max(((c, p) for c, p in acc if p in info.prompts), key=lambda k: acc[k])
    else:
        cam, prompt = default_cam, info.prompts[0]
    s = scores[cam][prompt]
    base = baseline_scores(ix, rows)
    gen = {}
    for split, plist in (("train_prompts", info.prompts), ("held_out_prompts", info.held_out_prompts)):
        taus = [trajectory_taus(ix, rows, scores[cam][p]) for p in plist]
        gen[split] = {"accuracy": float(np.mean([acc[cam, p] for p in plist])),
                      "tau_expert": mean_or_none([t for d in taus for t in d["expert"]]),
                      "tau_random": mean_or_none([t for d in taus for t in d["random"]])}
    taus = trajectory_taus(ix, rows, s)
    vocs = expert_vocs(ix, rows, s)
    return {
        "task": task, "camera": cam, "prompt": prompt, "pairs": int(len(a)), "frames": int(len(rows)),
        "accuracy": acc[cam, prompt],
        "baselines": {k: pairwise_accuracy(v[a], v[b], r[a], r[b]) for k, v in base.items()},
        "stratified": stratified_accuracy(s[a], s[b], r[a], r[b]),
        "tau": taus, "tau_mean": {k: mean_or_none(v) for k, v in taus.items()},
        "tau_step_baseline": {k: mean_or_none(v) for k, v in trajectory_taus(ix, rows, base["step_index"]).items()},
        "voc": {"mean": mean_or_none(vocs), "trajectories": len(vocs)},
        "policy_states": policy_states(ix, rows, s, base, config.pairs_per_task, rng),
        "prompt_generalisation": gen,
        "_pairs": (s[a], s[b], r[a], r[b], {k: (v[a], v[b]) for k, v in base.items()}),
        "_curves": (rows, s),
    }


def training_tau(model: RewardModel) -> tuple[float, bool]:
    """The RankNet temperature the model was trained with.

    Args:
        model: the model.

    Returns:
        Its recorded recipe's ``tau`` and True; for models without one (not made by rdino train), the paper's 2.0
        and False.
    """
    tau = model.config.training.recipe.tau
    return (float(tau), True) if tau is not None else (DEFAULT_TAU, False)


def calibrate(results: list[dict[str, Any]], config: EvalConfig, rng: np.random.Generator,
              tau_train: float = DEFAULT_TAU) -> tuple[Calibrator, dict[str, Any]]:
    """Fit temperature + isotonic on a calibration split of (randomly oriented) pairs; ECE on the test split.

    The uncalibrated reference is the model's own training probability, ``sigmoid(ds / tau_train)``.

    Args:
        results: the tasks' results (:func:`evaluate_task`; their ``_pairs``).
        config: the evaluation's config (``calibration_fraction``).
        rng: draws the orientations and the split.
        tau_train: the training temperature.

    Returns:
        The fitted calibrator, and the report's ``calibration`` section (split sizes, temperature, ECE and
        reliability tables of the raw, temperature and isotonic probabilities; ECE on saved-policy states when
        there are any).
    """
    sa, sb, ra, rb = (np.concatenate([res["_pairs"][k] for res in results]) for k in range(4))
    flip = rng.random(len(sa)) < 0.5  # pairs were sampled oriented; calibration needs both labels
    ds_ = np.where(flip, sb - sa, sa - sb)
    y = np.where(flip, 0.0, 1.0)
    order = rng.permutation(len(ds_))
    cut = int(config.calibration_fraction * len(order))
    fit_i, test_i = order[:cut], order[cut:]
    cal = Calibrator.fit(ds_[fit_i], y[fit_i])
    out = {"fit_pairs": int(len(fit_i)), "test_pairs": int(len(test_i)), "temperature": cal.temperature,
           "ece_binning": "15 equal-width bins of predicted probability on the test split"}
    out["training_tau"] = float(tau_train)
    for name, p in (("raw_sigmoid_training_tau", 1 / (1 + np.exp(-np.clip(ds_[test_i] / tau_train, -50, 50)))),
                    ("temperature_fit", cal.probability(ds_[test_i], "temperature")),
                    ("isotonic", cal.probability(ds_[test_i], "isotonic"))):
        ece, table = expected_calibration_error(p, y[test_i])
        out[name] = {"ece": ece, "reliability": table}
    mine = [r["policy_states"]["_pairs"] for r in results if r.get("policy_states")]
    if mine:  # the same calibrator, applied where it was not fitted: the states a learning policy visits
        pa, pb = (np.concatenate([m[k] for m in mine]) for k in range(2))
        flip = rng.random(len(pa)) < 0.5
        d, yy = np.where(flip, pb - pa, pa - pb), np.where(flip, 0.0, 1.0)
        out["policy_states"] = {"pairs": int(len(d)), **{name: expected_calibration_error(
            cal.probability(d, name), yy)[0] for name in ("temperature", "isotonic")}}
    return cal, out


def pooled(results: list[dict[str, Any]]) -> dict[str, Any]:
    """The tasks' pairs pooled: the report's ``overall`` (or ``held_out``) section.

    Args:
        results: the tasks' results (:func:`evaluate_task`).

    Returns:
        Accuracy, pairs, |dr|-stratified accuracy, the baselines (overall and stratified), mean taus, the step
        baseline's taus, mean VOC, and ``policy_states`` when any task has saved-policy states.
    """
    sa, sb, ra, rb = (np.concatenate([res["_pairs"][k] for res in results]) for k in range(4))
    base = {k: (np.concatenate([res["_pairs"][4][k][0] for res in results]),
                np.concatenate([res["_pairs"][4][k][1] for res in results])) for k in BASELINES}
    return {"accuracy": pairwise_accuracy(sa, sb, ra, rb), "pairs": int(len(sa)),
            "stratified": stratified_accuracy(sa, sb, ra, rb),
            "baselines": {k: pairwise_accuracy(a, b, ra, rb) for k, (a, b) in base.items()},
            "baselines_stratified": {k: stratified_accuracy(a, b, ra, rb) for k, (a, b) in base.items()},
            "tau_mean": {k: mean_or_none([t for res in results for t in res["tau"][k]]) for k in ("expert", "random")},
            "tau_step_baseline": {k: mean_or_none([res["tau_step_baseline"][k] for res in results
                                            if res["tau_step_baseline"][k] is not None]) for k in ("expert", "random")},
            "voc": mean_or_none([res["voc"]["mean"] for res in results if res["voc"]["mean"] is not None]),
            **({"policy_states": pooled_policy_states(results)} if any(r["policy_states"] for r in results) else {})}


def pooled_policy_states(results: list[dict[str, Any]]) -> dict[str, Any]:
    """The saved-policy states of every task that has them, pooled.

    Args:
        results: the tasks' results (at least one with ``policy_states``).

    Returns:
        ``tasks``, ``pairs``, ``accuracy``, ``tau_mean`` and mean ``overrating``.
    """
    mine = [r for r in results if r["policy_states"]]
    sa, sb, ra, rb = (np.concatenate([r["policy_states"]["_pairs"][k] for r in mine]) for k in range(4))
    return {"tasks": [r["task"] for r in mine], "pairs": int(len(sa)), "accuracy": pairwise_accuracy(sa, sb, ra, rb),
            "tau_mean": mean_or_none([t for r in mine for t in r["tau"].get("policy", [])]),
            "overrating": mean_or_none([r["policy_states"]["overrating"] for r in mine])}


QUALITY_GOALS = {"margin": 0.05, "small_bins_below": 0.1, "tau_random": 0.3, "tau_expert": 0.6}
"""What "beats the trivial baselines" means here: overall accuracy above the best baseline by ``margin``, above the
best baseline in every |dr| bin below ``small_bins_below``, and these mean Kendall taus."""


def verdict(overall: dict[str, Any], goals: dict[str, float] = QUALITY_GOALS) -> dict[str, Any]:
    """Whether the model beats every trivial baseline, and where it does not (the report's first section).

    Args:
        overall: the pooled numbers (:func:`pooled`).
        goals: the thresholds (:data:`QUALITY_GOALS`).

    Returns:
        ``beats_baselines``, the ``checks`` behind it, the ``goals``, the best baseline and the margin over it,
        the small |dr| bins (model against the best baseline) and the failing ones.
    """
    best_name = max(BASELINES, key=lambda k: overall["baselines"][k])
    margin = overall["accuracy"] - overall["baselines"][best_name]
    bins, failing = [], []
    for k, row in enumerate(overall["stratified"]):
        if row["hi"] > goals["small_bins_below"] + 1e-9 or not row["pairs"]:
            continue
        best = max(overall["baselines_stratified"][n][k]["accuracy"] for n in BASELINES)
        bins.append({"lo": row["lo"], "hi": row["hi"], "model": row["accuracy"], "best_baseline": best,
                     "beats": bool(row["accuracy"] > best)})
        if not row["accuracy"] > best:
            failing.append(f"[{row['lo']:.2f}, {row['hi']:.2f})")
    tau = overall["tau_mean"]
    checks = {"overall_margin": bool(margin >= goals["margin"]), "small_bins": not failing,
              "tau_random": bool(tau["random"] is not None and tau["random"] >= goals["tau_random"]),
              "tau_expert": bool(tau["expert"] is not None and tau["expert"] >= goals["tau_expert"])}
    return {"beats_baselines": all(checks.values()), "checks": checks, "goals": dict(goals),
            "best_baseline": best_name, "margin": float(margin), "small_bins": bins, "failing_bins": failing}


def evaluate(config: EvalConfig, model: RewardModel | None = None, progress: bool = True) -> dict[str, Any]:
    """Run the whole evaluation: ``report.json``, ``report.md``, the plots and ``calibration.json`` into
    ``config.out`` (and into the model directory with ``save_calibration``); the model's calibrator is set.

    Args:
        config: what to evaluate.
        model: the model, already loaded; None: loaded from ``config.model``.
        progress: a progress bar over the tasks.

    Returns:
        The report (``report.json``'s content).

    Raises:
        ValueError: ``save_calibration`` with a hub repo as the model (and :func:`ensure_features`' errors).
    """
    model = model or RewardModel.from_pretrained(config.model)
    ds = Dataset(config.dataset)
    cache = ensure_features(config, model, ds)
    rng = np.random.default_rng(config.seed)
    trained = set(model.config.training.tasks or ds.tasks)
    results = [evaluate_task(model, cache, ds, t, config, rng) for t in tqdm(ds.tasks, desc="evaluate",
                                                                            disable=not progress)]
    known = [r for r in results if r["task"] in trained]
    held = [r for r in results if r["task"] not in trained]
    tau, recorded = training_tau(model)
    cal, calib = calibrate(known or results, config, rng, tau)
    calib["training_tau_recorded"] = recorded
    model.calibrator = cal
    config.out.mkdir(parents=True, exist_ok=True)
    cal_text = json.dumps({**cal.to_dict(), "fitted_on": run_relative(ds.root, config.out)}) + "\n"
    (config.out / CALIBRATION_NAME).write_text(cal_text)
    if config.save_calibration:
        if head_repo(config.model):
            raise ValueError(f"--save-calibration writes into the model directory, but {config.model} is a hub repo; "
                             "the calibration is in the report directory (publish/push from a local copy)")
        (config.model / CALIBRATION_NAME).write_text(cal_text)
    report = {
        "model": (str(config.model) if head_repo(config.model) or not config.model.exists()  # a repo or registry name
                  else run_relative(config.model, config.out)),
        "dataset": run_relative(ds.root, config.out),
        "encoder": {**{k: getattr(model.config, k) for k in ("encoder_name", "encoder_weights", "encoder_fingerprint",
                                                             "surrogate", "image_size")},
                    "encoder_family": model.config.encoder.family, "encoder_format": model.config.encoder.format},
        "selection": ("best camera configuration and prompt per task (selected on these pairs, as in the paper)"
                      if config.best_config else "default camera configuration, first training prompt"),
        "cameras": list(model.config.render.cameras),
        "precision": precision_section(cache, model),
        "trained_tasks": sorted(trained), "held_out_tasks": [r["task"] for r in held],
        "overall": pooled(known) if known else None, "held_out": pooled(held) if held else None,
        "verdict": verdict(pooled(known)) if known else None,
        "calibration": calib,
        "prompt_generalisation": _prompt_deltas(known),
        "tasks": [_public(r) for r in results],
    }
    (config.out / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    write_plots(report, results, ds, config.out, config.curves)
    write_report(report, config.out)
    return report


def _public(result: dict[str, Any]) -> dict[str, Any]:
    """A task's result without the arrays kept for pooling (``_pairs``, ``_curves``), for report.json."""
    out = {k: v for k, v in result.items() if not k.startswith("_")}
    if out.get("policy_states"):
        out["policy_states"] = {k: v for k, v in out["policy_states"].items() if not k.startswith("_")}
    return out


def _prompt_deltas(results: list[dict[str, Any]]) -> dict[str, Any] | None:
    if not results:
        return None
    out = {}
    for key in ("accuracy", "tau_expert", "tau_random"):
        tr = [r["prompt_generalisation"]["train_prompts"][key] for r in results]
        ho = [r["prompt_generalisation"]["held_out_prompts"][key] for r in results]
        tr, ho = [x for x in tr if x is not None], [x for x in ho if x is not None]
        if tr and ho:
            out[key] = {"train_prompts": float(np.mean(tr)), "held_out_prompts": float(np.mean(ho)),
                        "delta": float(np.mean(ho) - np.mean(tr))}
    return out
