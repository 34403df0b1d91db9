"""Shipping trained heads: copy a model into ``weights/<name>`` (float16 head), record checksums in
``weights/registry.json``, verify them, and push a head to a Hugging Face Hub model repo.

``weights/`` in the repository is the source of truth; the wheel carries it as package data
(``rewarding_dino_gym/weights``), so an installed package has its default head offline.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import huggingface_hub
import torch

from rewarding_dino_gym.collect.dataset import run_relative
from rewarding_dino_gym.common.checksums import mismatched, sha256
from rewarding_dino_gym.evaluation.evaluate import verdict
from rewarding_dino_gym.evaluation.report import write_report
from rewarding_dino_gym.hub.registry import REGISTRY_NAME, entry_dir, read_registry
from rewarding_dino_gym.model.calibration import Calibrator
from rewarding_dino_gym.model.families import family_of
from rewarding_dino_gym.model.reward_model import CALIBRATION_NAME, RewardModel, RewardModelConfig, recorded_recipe


def registry_entry(root: Path, name: str) -> dict[str, Any]:
    """A registered head's registry entry.

    Args:
        root: the heads folder (its ``registry.json``).
        name: the head's registry name.

    Returns:
        The entry: path, encoder, tasks, sha256 of each file, ...

    Raises:
        ValueError: no head of that name is registered (the message names those that are).
        FileNotFoundError: ``root`` has no ``registry.json``.

    Example:
        >>> from rewarding_dino_gym.hub.registry import PACKAGE_WEIGHTS
        >>> registry_entry(PACKAGE_WEIGHTS, "rdino-surrogate-v2-s16d4-64m02-24task")["image_size"]
        64
    """
    models = read_registry(root)["models"]
    if name not in models:
        raise ValueError(f"no registered head {name!r}; registered: {sorted(models)}")
    return models[name]


PLOTS = ("reward_curves.png", "stratified_accuracy.png", "reliability.png", "tau_distributions.png")


def _portable(value: Any, start: Path) -> Any:
    """An absolute path string made relative to ``start``; anything else unchanged."""

    if isinstance(value, str) and Path(value).is_absolute():
        return run_relative(value, start)
    return value


def absolute_paths(obj: Any, where: str = "") -> list[str]:
    """Every string in a JSON-like object that is an absolute path (POSIX, or a Windows drive path).

    Args:
        obj: the object (dicts, lists, strings, other values).
        where: the key path of ``obj`` itself, prefixed to each finding.

    Returns:
        ``"<key path>: <path>"`` per absolute path found.

    Example:
        >>> absolute_paths({"dataset": "/home/me/data", "runs": ["best", "C:\\\\runs"], "epochs": 3})
        ['.dataset: /home/me/data', '.runs[1]: C:\\\\runs']
    """
    if isinstance(obj, dict):
        return [x for k, v in obj.items() for x in absolute_paths(v, f"{where}.{k}")]
    if isinstance(obj, list):
        return [x for i, v in enumerate(obj) for x in absolute_paths(v, f"{where}[{i}]")]
    if isinstance(obj, str) and len(obj) > 1 and (obj.startswith("/") or obj[1:3] == ":\\"):
        return [f"{where}: {obj}"]
    return []


def _copy_report(report_dir: Path, dest: Path) -> None:
    """The report with its paths made relative to the published folder, and report.md rendered from it."""

    rep_path = report_dir / "report.json"
    if not rep_path.is_file():
        return
    report = json.loads(rep_path.read_text())
    if report.get("overall") and not report.get("verdict"):
        report["verdict"] = _report_verdict(report)  # reports written before the verdict existed
    report["dataset"] = _portable(report["dataset"], report_dir)  # relative to the run that made the report
    report["model"] = "."  # the published folder is the model
    (dest / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    write_report(report, dest)
    for f in PLOTS:
        if (report_dir / f).is_file():
            shutil.copy(report_dir / f, dest / f)


def _report_verdict(report: dict[str, Any]) -> dict[str, Any] | None:
    """The report's verdict; computed from its overall numbers for reports written before verdicts existed."""

    return report.get("verdict") or (verdict(report["overall"]) if report.get("overall") else None)


def _check_beats_baselines(report_dir: Path | None) -> None:
    """Refuse to ship a head whose own evaluation report says it does not beat the trivial baselines."""
    if report_dir is None or not (report_dir / "report.json").is_file():
        return
    v = _report_verdict(json.loads((report_dir / "report.json").read_text()))
    if v is not None and not v["beats_baselines"]:
        failed = sorted(k for k, ok in v["checks"].items() if not ok)
        raise ValueError(f"{report_dir / 'report.json'}: the model does not beat the trivial baselines (failed "
                         f"checks {failed}; see report.md's verdict), so it is not shipped; train it further")


def publish(model_dir: Path, report_dir: Path | None, root: Path, name: str, make_default: bool = True) -> Path:
    """Write ``root/name`` (config, float16 head, calibration, report) and register it with checksums.

    Calibration comes from ``report_dir`` (where ``rdino evaluate`` writes it), else from the model directory.
    A head whose report's verdict says it does not beat the trivial baselines is refused.
    Paths recorded by training and evaluation are made relative, and the result is checked to name no absolute
    path of this machine.

    Args:
        model_dir: the trained model directory (``rdino train``'s ``best/``).
        report_dir: its evaluation report directory (``rdino evaluate --out``); None: no report is shipped.
        root: the heads folder (``weights/``); its ``registry.json`` is created or updated.
        name: the head's registry name (its folder under ``root``).
        make_default: make it the registry's default head (a registry without a default gets it anyway).

    Returns:
        The published folder, ``root/name``.

    Raises:
        ValueError: the report's verdict says the model does not beat the trivial baselines, or a published
            JSON file would hold an absolute path.
    """
    _check_beats_baselines(report_dir)
    model = RewardModel.from_pretrained(model_dir)
    if report_dir is not None and (report_dir / CALIBRATION_NAME).is_file():
        model.calibrator = Calibrator.from_dict(json.loads((report_dir / CALIBRATION_NAME).read_text()))
    cfg = model.config
    if isinstance(cfg.metadata.get("history_tail"), dict):
        cfg.metadata["history_tail"].pop("losses", None)  # per-batch losses of runs made before 0.2
    if "dataset" in cfg.metadata:
        cfg.metadata["dataset"] = _portable(cfg.metadata["dataset"], model_dir.parent)
    dest = root / name
    model.save_pretrained(dest, dtype=torch.float16)
    if report_dir is not None:
        _copy_report(report_dir, dest)
    for f in sorted(dest.glob("*.json")):
        bad = absolute_paths(json.loads(f.read_text()))
        if bad:
            raise ValueError(f"{f} would ship absolute paths of this machine: {bad}; record paths relative to the run")
    reg_path = root / REGISTRY_NAME
    reg: dict[str, Any] = read_registry(root) if reg_path.is_file() else {"models": {}}
    cfg, enc = model.config, model.config.encoder
    reg["models"][name] = {
        "path": name, "encoder": enc.name, "encoder_family": enc.family,
        "encoder_hub_id": enc.encoder_family.hub_ids(enc.name)["timm"], "encoder_weights": enc.weights,
        "encoder_format": enc.format, "encoder_fingerprint": enc.fingerprint, "surrogate": bool(enc.surrogate),
        "surrogate_recipe": recorded_recipe(cfg),
        "image_size": enc.image_size, "cameras": list(cfg.render.cameras),
        "tasks": list(cfg.training.tasks),
        "sha256": {p.name: sha256(p) for p in sorted(dest.iterdir()) if p.suffix in (".json", ".safetensors")},
    }
    if make_default or "default" not in reg:
        reg["default"] = name
    reg_path.write_text(json.dumps(reg, indent=1) + "\n")
    return dest


def verify(root: Path) -> list[str]:
    """Check every registered head's files against their recorded sha256.

    Args:
        root: the heads folder.

    Returns:
        ``"<head>/<file>"`` for each file whose checksum does not match (or that is missing); empty when all match.

    Raises:
        FileNotFoundError: ``root`` has no ``registry.json``.

    Example:
        >>> from rewarding_dino_gym.hub.registry import PACKAGE_WEIGHTS
        >>> verify(PACKAGE_WEIGHTS)
        []
    """
    reg = read_registry(root)
    return [f"{name}/{fname}" for name, entry in reg["models"].items()
            for fname in mismatched(entry_dir(root, entry), entry["sha256"])]


def model_card(root: Path, name: str) -> str:
    """A Markdown model card for a registered head, from its config, metadata and report.

    Args:
        root: the heads folder.
        name: the head's registry name.

    Returns:
        The card: encoder (surrogate said in bold), views, tasks, prompts, data, recipe, validation and evaluation
        numbers, limitations.

    Raises:
        ValueError: no head of that name is registered.

    Example:
        >>> from rewarding_dino_gym.hub.registry import PACKAGE_WEIGHTS
        >>> model_card(PACKAGE_WEIGHTS, "rdino-surrogate-v2-s16d4-64m02-24task").splitlines()[0]
        '## `rdino-surrogate-v2-s16d4-64m02-24task`'
    """

    entry = registry_entry(root, name)
    typed = RewardModelConfig.from_dict(json.loads((entry_dir(root, entry) / "config.json").read_text()))
    cfg, train, rep_path = typed.to_dict(), typed.training, entry_dir(root, entry) / "report.json"
    meta, rec = cfg["metadata"], cfg["training"]["recipe"]
    rep = json.loads(rep_path.read_text()) if rep_path.is_file() else None
    recipe, spec = recorded_recipe(typed), typed.encoder
    family = spec.encoder_family
    kind = ("portable recipe" if recipe == family.surrogate_recipe
            else "withdrawn recipe" if recipe in family.withdrawn_recipes else "another recipe than this library's")
    enc = (f"**SURROGATE**: seeded random-init (seed {spec.seed}, {kind} v{recipe}), not pretrained {family.title}"
           if spec.surrogate else f"pretrained {family.title} ({spec.weights}, {spec.format or 'format not recorded'})")
    if spec.model_kwargs:
        enc += f"; timm build arguments {spec.model_kwargs} (e.g. fewer blocks: a reduced surrogate)"
    keep = float(cfg["render"].get("mesh_keep", 1.0))
    meshes = "" if keep == 1.0 else f"; visual meshes simplified to {keep:g} of their triangles (RenderSpec.mesh_keep)"
    lines = [f"## `{name}`", "",
             f"- encoder: `{spec.name}`, {enc}; fingerprint `{spec.fingerprint}`",
             f"- text encoder: `{cfg['text_encoder']}`",
             f"- resolution {spec.image_size} px; views {cfg['render']['cameras']} (second view trained on "
             f"{train.second_view_choices}); fast render {cfg['render']['fast']}{meshes}; corner cameras rotated 180°; "
             f"gripper-camera jitter during collection ±{cfg['render']['jitter_pos']} m / "
             f"±{cfg['render']['jitter_rot_deg']}°",
             f"- tasks: {', '.join(train.tasks)}",
             "- training prompts: " + "; ".join(f"{t}: {', '.join(repr(p) for p in ps)}"
                                               for t, ps in train.prompts.items()),
             f"- data: {meta.get('dataset_frames')} frames collected, {meta.get('training_rows')} training frames "
             "after dedup and the validation split",
             f"- recipe: {train.supervision} supervision, RankNet tau {rec.get('tau')}, AdamW lr {rec.get('lr')} "
             f"({rec.get('lr_schedule')}), weight decay {rec.get('weight_decay')}, batch {rec.get('batch_size')}, "
             f"{rec.get('epochs')} epochs x {rec.get('pairs_per_epoch')} pairs (preset {rec.get('preset')})",
             "- validation pairwise accuracy (held-out trajectories): "
             + (f"{train.val_accuracy:.3f}" if train.val_accuracy is not None else "not validated"),
             f"- head: float16 safetensors, sha256 `{entry['sha256'].get('head.safetensors', '')[:16]}...`"]
    if rep and rep.get("overall"):
        o = rep["overall"]
        lines.append(f"- evaluation set (other seed): pairwise accuracy {o['accuracy']:.3f} vs baselines policy kind "
                     f"{o['baselines']['policy_kind']:.3f}, step index {o['baselines']['step_index']:.3f}, both "
                     f"{o['baselines']['policy_then_step']:.3f}; Kendall tau random {o['tau_mean']['random']:.3f}, "
                     f"expert {o['tau_mean']['expert']:.3f}; ECE isotonic {rep['calibration']['isotonic']['ece']:.4f}")
        if rep.get("held_out"):
            lines.append(f"- held-out tasks {rep['held_out_tasks']}: accuracy {rep['held_out']['accuracy']:.3f}")
        lines += ["", "| task | accuracy | best baseline | Kendall tau random | Kendall tau expert |",
                  "|---|---|---|---|---|"]
        held = set(rep.get("held_out_tasks") or [])
        lines += [f"| {t['task']}{' (held out)' if t['task'] in held else ''} | {t['accuracy']:.3f} | "
                  f"{max(t['baselines'].values()):.3f} | {t['tau_mean']['random']:.3f} | "
                  f"{t['tau_mean']['expert']:.3f} |" for t in rep.get("tasks", [])]
        lines += ["", "- full report: `report.md` beside the weights"]
    lines += ["- limitations: " + (f"trained on the random-init surrogate encoder, so it says nothing about "
                                   f"{family.title} features; " if spec.surrogate else "")
              + "small CPU-scale dataset; image-based, so partially observable; not a success detector.", ""]
    return "\n".join(lines)


def push(root: Path, name: str, repo_id: str, token: str | None = None, private: bool = False,
         api: huggingface_hub.HfApi | None = None) -> str:
    """Upload a registered head (its files, checksums verified, its model card as ``README.md`` and its
    ``registry_entry.json``) to a Hub model repo, created when missing. Nothing is uploaded when a checksum does
    not match.

    Args:
        root: the heads folder.
        name: the head's registry name.
        repo_id: the Hub repo (``user/repo``).
        token: the Hugging Face token; None: the login of ``hf auth login`` / ``$HF_TOKEN``.
        private: create the repo private.
        api: an ``huggingface_hub.HfApi`` (tests pass a stand-in); None: one made with ``token``.

    Returns:
        The commit URL.

    Raises:
        ValueError: a checksum of the head's files does not match, or no head of that name is registered.
        RuntimeError: ``HF_HUB_OFFLINE`` is set, or (no ``api``) there are no Hugging Face credentials.
    """
    entry = registry_entry(root, name)
    bad = [b for b in verify(root) if b.startswith(f"{name}/")]
    if bad:
        raise ValueError(f"checksum mismatch in {bad}: refusing to push; restore the files or republish the head")
    if os.environ.get("HF_HUB_OFFLINE", "0") not in ("0", "", "false", "False"):
        raise RuntimeError("HF_HUB_OFFLINE is set: unset it to push to the Hub")
    if api is None:
        if token is None and huggingface_hub.get_token() is None:
            raise RuntimeError("no Hugging Face credentials: run `hf auth login`, set $HF_TOKEN, or pass --token")
        api = huggingface_hub.HfApi(token=token)
    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp) / name
        shutil.copytree(entry_dir(root, entry), stage)
        (stage / "README.md").write_text(_hub_card(root, name, entry))
        (stage / "registry_entry.json").write_text(json.dumps({name: entry}, indent=1) + "\n")
        api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
        info = api.upload_folder(repo_id=repo_id, repo_type="model", folder_path=str(stage),
                                 commit_message=f"rewarding_dino_gym head {name}")
    return str(getattr(info, "commit_url", info))


def _hub_card(root: Path, name: str, entry: dict[str, Any]) -> str:
    family = entry.get("encoder_family") or family_of(entry["encoder"]).name  # older entries: the name's family
    tags = ["reward-model", "robotics", "gymnasium", "rewarding-dino"] + (["surrogate-encoder"] if entry["surrogate"]
                                                                          else [str(family)])
    front = "---\nlicense: mit\nlibrary_name: rewarding_dino_gym\ntags:\n" + "".join(f"- {t}\n" for t in tags)
    usage = ("\nLoad it with `RewardModel.from_pretrained(DIR)` after `huggingface_hub.snapshot_download"
             "(REPO_ID)`; checksums of the files are in `registry_entry.json` (`rdino heads verify`).\n")
    return front + "---\n\n" + model_card(root, name) + usage
