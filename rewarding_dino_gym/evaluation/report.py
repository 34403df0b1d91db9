"""Evaluation report: report.md (leading with the informative figures) and PNG plots."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rewarding_dino_gym.common.defaults import DEFAULT_TAU
from rewarding_dino_gym.common.plotting import subplots
from rewarding_dino_gym.model.families import LEGACY_FAMILY, get_family

if TYPE_CHECKING:
    from rewarding_dino_gym.collect.dataset import Dataset


def _f(x: float | None, digits: int = 3) -> str:
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{digits}f}"


def _raw_key(cal: dict[str, Any]) -> str:
    """The uncalibrated-probability entry (named after the fixed 2.0 in reports written before 0.2)."""
    return "raw_sigmoid_training_tau" if "raw_sigmoid_training_tau" in cal else "raw_sigmoid_ds_over_2"


def table_head(*columns: str) -> list[str]:
    """A Markdown table's header and delimiter rows, one delimiter per column: a ``|`` inside a column's name
    (``|dr|``) is escaped, so it does not split the cell (a delimiter row with another count than the header's
    makes Markdown show the table as text).

    Args:
        *columns: the column names.

    Returns:
        The two lines.
    """
    names = [c.replace("|", "\\|") for c in columns]
    return ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]


def model_line(report: dict[str, Any], out: Path) -> str:
    """The report's ``- model:`` line: the recorded model (a path relative to the report, a registry name or a hub
    repo); ``.`` (a report inside its model's folder, as a published head's is) is named by that folder.

    Args:
        report: the report (``report["model"]``).
        out: the folder the report is written to.

    Returns:
        The line.
    """
    model = str(report["model"])
    if model in ("", "."):
        return f"- model: `{Path(out).resolve().name}` (the folder of this report)"
    return f"- model: `{model}`"


def encoder_banner(enc: dict[str, Any]) -> str:
    """The report's first line: which encoder made the numbers, in bold capitals when it is the surrogate.

    Args:
        enc: the report's ``encoder`` section (``surrogate``, ``encoder_name``, ``encoder_weights``,
            ``encoder_fingerprint``, ``encoder_family``; reports from before families have no family: DINOv3).

    Returns:
        The Markdown line.

    Example:
        >>> encoder_banner({"surrogate": False, "encoder_name": "vit_small_patch14_dinov2.lvd142m",
        ...                 "encoder_weights": "hub", "encoder_fingerprint": "0123abcd"})
        'Encoder `vit_small_patch14_dinov2.lvd142m` weights `hub` (fingerprint `0123abcd`).'
    """
    if enc["surrogate"]:
        # reports made before encoder families were recorded are DINOv3's
        title = get_family(enc.get("encoder_family") or LEGACY_FAMILY).title
        return (f"**SURROGATE ENCODER**: seeded random-init `{enc['encoder_name']}` (fingerprint "
                f"`{enc['encoder_fingerprint']}`), *not* pretrained {title}. These numbers check the pipeline, "
                "not the value of its features.")
    return (f"Encoder `{enc['encoder_name']}` weights `{enc['encoder_weights']}` "
            f"(fingerprint `{enc['encoder_fingerprint']}`).")


def precision_line(p: dict[str, Any] | None) -> str:
    """The report's ``- precision:`` line: what the evaluation tokens (and the head's training tokens) were computed
    in; reports from before it say nothing, and an int8 one names its backend.

    Args:
        p: the report's ``precision`` section (:func:`~.evaluate.precision_section`); None: not recorded.

    Returns:
        The Markdown line.

    Example:
        >>> precision_line({"embedding": "int8", "head": "fp32", "training_embedding": "fp32",
        ...                 "encoder_path": {"path": "ort-int8", "recipe": 1}})
        '- precision: encoder tokens int8 (ort-int8, recipe r1), head fp32; the head was trained on fp32 tokens'
    """
    if not p:
        return "- precision: not recorded"
    path = p.get("encoder_path")
    line = f"- precision: encoder tokens {p['embedding']}" + (f" ({path['path']}, recipe r{path['recipe']})"
                                                              if path else "") + f", head {p['head']}"
    trained = p.get("training_embedding")
    return line + (f"; the head was trained on {trained} tokens" if trained else "")


def verdict_lines(v: dict[str, Any] | None) -> list[str]:
    """The report's first finding: does the model beat every trivial baseline, and where not.

    Args:
        v: the report's ``verdict`` (:func:`~.evaluate.verdict`); None: no trained task was evaluated.

    Returns:
        The ``## Verdict`` section's lines; none without a verdict.
    """
    if not v:
        return []
    g, c = v["goals"], v["checks"]
    failed = "; ".join(k.replace("_", " ") for k, ok in c.items() if not ok)
    # The tau goals are absolute (the paper's, set on Meta-World), not baselines: a model that beats every
    # baseline's accuracy and misses only them is not said to lose to a baseline.
    if v["beats_baselines"]:
        head = "**Beats every trivial baseline** by the goals below."
    elif c["overall_margin"] and c["small_bins"]:
        head = f"**Beats every trivial baseline's accuracy, but misses the tau goals**: {failed}."
    else:
        head = f"**Does NOT beat every trivial baseline**: {failed}."
    mark = {True: "yes", False: "**no**"}
    lines = ["## Verdict", "", head, "",
             f"- overall accuracy minus the best baseline ({v['best_baseline'].replace('_', ' ')}): "
             f"{v['margin']:+.3f} (goal >= {g['margin']:+.2f}): {mark[c['overall_margin']]}",
             f"- above the best baseline in every |dr| bin below {g['small_bins_below']}: {mark[c['small_bins']]}"
             + (f" (not in {', '.join(v['failing_bins'])})" if v["failing_bins"] else ""),
             f"- Kendall tau random >= {g['tau_random']}: {mark[c['tau_random']]}; expert >= {g['tau_expert']}: "
             f"{mark[c['tau_expert']]}", ""]
    return lines


def write_report(report: dict[str, Any], out: Path) -> Path:
    """Write ``report.md``: the encoder banner, the verdict, the informative figures (small |dr| bins, taus),
    saved-policy states, per-task accuracy, calibration and prompt generalisation.

    Args:
        report: the report (:func:`~.evaluate.evaluate`'s, ``report.json``'s content).
        out: the report directory.

    Returns:
        The ``report.md`` path.
    """
    o, cal = report["overall"] or report["held_out"], report["calibration"]
    lines = ["# Reward model evaluation", "", encoder_banner(report["encoder"]), "",
             model_line(report, out), f"- dataset: `{report['dataset']}`",
             f"- cameras: {report['cameras']}; selection: {report['selection']}",
             precision_line(report.get("precision")),
             f"- trained tasks: {', '.join(report['trained_tasks'])}; held-out tasks: "
             f"{', '.join(report['held_out_tasks']) or 'none'}", "", *verdict_lines(report.get("verdict")),
             "## The informative figures", "",
             "Accuracy on the smallest reward differences, and Kendall tau on random trajectories (model vs the "
             "trivial baselines on the same pairs):", "",
             *table_head("|dr| bin", "pairs", "model", "policy kind", "step index", "policy+step")]
    for k, row in enumerate(o["stratified"][:4]):
        b = [o["baselines_stratified"][n][k]["accuracy"] for n in ("policy_kind", "step_index", "policy_then_step")]
        lines.append(f"| [{row['lo']:.2f}, {row['hi']:.2f}) | {row['pairs']} | {_f(row['accuracy'])} | "
                     + " | ".join(_f(x) for x in b) + " |")
    lines += ["", f"Kendall tau-b per trajectory (mean): random {_f(o['tau_mean']['random'])} "
              f"(step-index baseline {_f(o['tau_step_baseline']['random'])}), expert {_f(o['tau_mean']['expert'])} "
              f"(step-index baseline {_f(o['tau_step_baseline']['expert'])}). VOC (Spearman of the score with time "
              f"along successful expert trajectories, up to success; as GVL, ReWiND and Robometer report it): "
              f"{_f(o.get('voc'))}.", "", *policy_state_lines(report, o),
              "## Pairwise accuracy per task (|dr| >= 0.01)", "",
              *table_head("task", "pairs", "model", "policy kind", "step index", "policy+step", "tau random",
                          "tau expert")]
    for t in report["tasks"]:
        b = t["baselines"]
        lines.append(f"| {t['task']} | {t['pairs']} | {_f(t['accuracy'])} | {_f(b['policy_kind'])} | "
                     f"{_f(b['step_index'])} | {_f(b['policy_then_step'])} | {_f(t['tau_mean']['random'])} | "
                     f"{_f(t['tau_mean']['expert'])} |")
    for name, block in (("trained tasks", report["overall"]), ("held-out tasks", report["held_out"])):
        if block:
            lines.append(f"| **all {name}** | {block['pairs']} | {_f(block['accuracy'])} | "
                         f"{_f(block['baselines']['policy_kind'])} | {_f(block['baselines']['step_index'])} | "
                         f"{_f(block['baselines']['policy_then_step'])} | {_f(block['tau_mean']['random'])} | "
                         f"{_f(block['tau_mean']['expert'])} |")
    lines += ["", "## Calibration of P(s0 > s1)", "",
              f"{cal['fit_pairs']} pairs to fit, {cal['test_pairs']} to test; ECE over {cal['ece_binning']}.", "",
              *table_head("method", "ECE"),
              f"| sigmoid(ds / {cal.get('training_tau', DEFAULT_TAU):g}) (training temperature"
              f"{'' if cal.get('training_tau_recorded', True) else ', not recorded: paper value'}) | "
              f"{_f(cal[_raw_key(cal)]['ece'], 4)} |",
              f"| temperature scaling (T = {_f(cal['temperature'])}) | {_f(cal['temperature_fit']['ece'], 4)} |",
              f"| isotonic regression | {_f(cal['isotonic']['ece'], 4)} |", ""]
    g = report.get("prompt_generalisation") or {}
    if g:
        lines += ["## Generalisation to held-out prompt paraphrases", "",
                  *table_head("metric", "training prompts", "held-out prompts", "delta")]
        lines += [f"| {k} | {_f(v['train_prompts'])} | {_f(v['held_out_prompts'])} | {_f(v['delta'])} |"
                  for k, v in g.items()]
    lines += ["", "Plots: `stratified_accuracy.png`, `tau_distributions.png`, `reliability.png`, `reward_curves.png`."]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def policy_state_lines(report: dict[str, Any], o: dict[str, Any]) -> list[str]:
    """The section on saved-policy states (the states a learning policy visits), when the dataset has them.

    Args:
        report: the report (its ``tasks`` and ``calibration``).
        o: the pooled block the section sums up (``overall``, else ``held_out``).

    Returns:
        The section's lines; none when ``o`` has no saved-policy states.
    """
    ps = o.get("policy_states")
    if not ps:
        return []
    cal = report["calibration"].get("policy_states", {})
    lines = ["## Saved-policy states", "",
             "States of saved policies' rollouts (`rdino collect --policies`; policies the head never saw, if it is "
             "to say anything about a learning policy): pairwise accuracy among them, Kendall tau per rollout, the "
             "calibration fitted above applied to their pairs, and overrating (mean score percentile minus reward "
             "percentile of these states among all of the task's states; > 0: the head overrates them).", "",
             *table_head("task", "frames", "pairs", "model", "policy kind", "step index", "policy+step", "tau",
                         "overrating")]
    for t in report["tasks"]:
        p = t.get("policy_states")
        if p:
            b = p["baselines"]
            lines.append(f"| {t['task']} | {p['frames']} | {p['pairs']} | {_f(p['accuracy'])} | "
                         f"{_f(b.get('policy_kind'))} | {_f(b.get('step_index'))} | {_f(b.get('policy_then_step'))} | "
                         f"{_f(t['tau_mean'].get('policy'))} | {_f(p['overrating'])} |")
    lines += [f"| **all** | | {ps['pairs']} | {_f(ps['accuracy'])} | | | | {_f(ps['tau_mean'])} | "
              f"{_f(ps['overrating'])} |", "",
              f"ECE on these pairs: temperature {_f(cal.get('temperature'), 4)}, isotonic {_f(cal.get('isotonic'), 4)} "
              f"({cal.get('pairs', 0)} pairs).", ""]
    return lines


def write_plots(report: dict[str, Any], results: list[dict[str, Any]], ds: Dataset, out: Path, curves: int) -> None:
    """Write the report's PNG plots: ``stratified_accuracy.png``, ``tau_distributions.png``, ``reliability.png``
    and ``reward_curves.png``.

    Args:
        report: the report.
        results: the tasks' results, with their arrays (``_curves``: rows and scores).
        ds: the evaluation dataset (its index: trajectories, steps, rewards).
        out: the report directory.
        curves: trajectories per task and policy kind drawn in the reward-curve plot.
    """
    _stratified_plot(report, out)
    _tau_plot(results, out)
    _reliability_plot(report["calibration"], out)
    _curves_plot(results, ds, out, curves)


def _stratified_plot(report: dict[str, Any], out: Path) -> None:
    fig, ax = subplots(figsize=(8, 4.5))
    blocks = (("trained tasks", report["overall"], "o-"), ("held-out tasks", report["held_out"], "s-"))
    for name, block, style in blocks:
        if not block:
            continue
        x = [f"{r['lo']:.2f}-{r['hi']:.2f}" for r in block["stratified"]]
        ax.plot(x, [r["accuracy"] for r in block["stratified"]], style, lw=2, label=f"model, {name}")
        if name == "trained tasks":
            for b, ls in (("policy_kind", ":"), ("step_index", "--"), ("policy_then_step", "-.")):
                ax.plot(x, [r["accuracy"] for r in block["baselines_stratified"][b]], ls, color="gray",
                        label=f"baseline: {b}")
    ax.set_xlabel("|normalised reward difference| bin")
    ax.set_ylabel("pairwise accuracy")
    ax.set_ylim(0, 1.02)
    ax.axhline(0.5, color="k", lw=0.5)
    ax.legend(fontsize=8)
    ax.set_title("Pairwise accuracy stratified by reward difference" + (" (SURROGATE encoder)"
                                                                        if report["encoder"]["surrogate"] else ""))
    ax.tick_params(axis="x", labelrotation=30)
    fig.tight_layout()
    fig.savefig(out / "stratified_accuracy.png", dpi=100)


def _tau_plot(results: list[dict[str, Any]], out: Path) -> None:
    fig, ax = subplots(figsize=(max(6, 1.6 * len(results)), 4.5))
    data, labels, colors = [], [], []
    for r in results:
        for kind, c in (("expert", "tab:blue"), ("random", "tab:orange"), ("policy", "tab:green")):
            if kind not in r["tau"]:
                continue  # saved-policy rollouts, only where the dataset has them
            data.append(r["tau"][kind] or [np.nan])
            labels.append(f"{r['task'].replace('-v3', '')}\n{kind}")
            colors.append(c)
    box = ax.boxplot(data, patch_artist=True)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
    for patch, c in zip(box["boxes"], colors):
        patch.set_facecolor(c)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_ylabel("Kendall tau-b per trajectory")
    ax.set_title("Rank correlation of predicted and ground-truth rewards")
    fig.tight_layout()
    fig.savefig(out / "tau_distributions.png", dpi=100)


def _reliability_plot(cal: dict[str, Any], out: Path) -> None:
    fig, axes = subplots(1, 3, figsize=(13, 4.2))
    titles = (f"sigmoid(ds/{cal.get('training_tau', DEFAULT_TAU):g})", f"temperature T={cal['temperature']:.2f}",
              "isotonic")
    for ax, key, title in zip(axes, (_raw_key(cal), "temperature_fit", "isotonic"), titles):
        rows = [r for r in cal[key]["reliability"] if r["count"]]
        ax.plot([0, 1], [0, 1], "k--", lw=1)
        ax.bar([r["confidence"] for r in rows], [r["frequency"] for r in rows], width=1 / 15, alpha=0.6,
               edgecolor="k")
        ax.set_title(f"{title}: ECE {cal[key]['ece']:.3f}")
        ax.set_xlabel("predicted P(s0 > s1)")
        ax.set_ylabel("observed frequency r0 > r1")
    fig.tight_layout()
    fig.savefig(out / "reliability.png", dpi=100)


def _curves_plot(results: list[dict[str, Any]], ds: Dataset, out: Path, curves: int) -> None:
    ix = ds.index
    fig, axes = subplots(len(results), 2, figsize=(11, 2.6 * len(results)), squeeze=False)
    for row, r in zip(axes, results):
        rows, s = r["_curves"]
        for ax, kind in zip(row, (0, 1)):
            trajs = np.unique(ix["traj"][rows][ix["policy"][rows] == kind])[:curves]
            for k, t in enumerate(trajs):
                m = ix["traj"][rows] == t
                order = np.argsort(ix["step"][rows][m])
                pred = s[m][order]
                pred = (pred - pred.min()) / (np.ptp(pred) or 1.0)
                ax.plot(ix["reward_norm"][rows][m][order], color="tab:blue", alpha=1 - 0.4 * k,
                        label="ground truth" if k == 0 else None)
                ax.plot(pred, color="tab:orange", alpha=1 - 0.4 * k, label="predicted (min-max)" if k == 0 else None)
            ax.set_title(f"{r['task']}, {'expert' if kind else 'random'}", fontsize=9)
            ax.set_xlabel("step")
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "reward_curves.png", dpi=90)
