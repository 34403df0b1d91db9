"""Every example script and every README Python snippet runs (tiny settings)."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from rewarding_dino_gym.model.reward_model import RewardModel
from tests.conftest import tiny_config

ROOT = Path(__file__).resolve().parent.parent


def load_example(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = RewardModel.from_config(tiny_config())
    path = tmp_path_factory.mktemp("w") / "model"
    model.save_pretrained(path)
    return path


@pytest.mark.parametrize("task, mode", [("window-close-v3", m) for m in ("sparse", "dense", "shaped",
                                                                        "shaped-analytic")]
                         + [("pick-cube", "dense"), ("pick-cube", "shaped-analytic")])
def test_train_ppo_every_mode(task, mode, tmp_path, tiny_weights):
    ppo = load_example("train_ppo")
    args = ppo.Args(task=task, mode=mode, steps=128, eval_freq=64, eval_episodes=1, n_steps=64,
                    batch_size=32, out=tmp_path, weights=str(tiny_weights) if mode == "shaped" else None)
    rows = ppo.train(args)
    assert [r["steps"] for r in rows] == [64, 128]
    assert all(0.0 <= r["solved_fraction"] <= 1.0 for r in rows)
    assert list(tmp_path.glob("*.csv")) and list((tmp_path / "tb").iterdir())


def test_train_ppo_resumes_where_it_stopped_and_refuses_other_settings(tmp_path):
    ppo = load_example("train_ppo")
    kw = dict(task="window-close-v3", mode="shaped-analytic", eval_freq=64, eval_episodes=1, n_steps=64,
              batch_size=32, n_envs=2, out=tmp_path)
    first = ppo.train(ppo.Args(steps=128, **kw))
    assert [r["steps"] for r in first] == [64, 128]
    run = ppo.Args(steps=128, **kw).run
    assert (tmp_path / "checkpoints" / f"{run}.zip").is_file()
    diag_rows = (tmp_path / f"{run}_diagnostics.csv").read_text().splitlines()
    assert diag_rows[0].startswith("steps,") and len(diag_rows) == 3  # header + one row per rollout of 64
    rows = ppo.train(ppo.Args(steps=192, **kw))  # the same command with more steps continues
    assert [r["steps"] for r in rows] == [64, 128, 192]
    assert [int(r["steps"]) for r in csv_rows(tmp_path / f"{run}.csv")] == [64, 128, 192]
    assert len((tmp_path / f"{run}_diagnostics.csv").read_text().splitlines()) == 4  # appended, not rewritten
    with pytest.raises(ValueError, match="settings differ"):
        ppo.train(ppo.Args(steps=256, **{**kw, "batch_size": 16}))
    fresh = ppo.train(ppo.Args(steps=64, resume=False, **kw))  # --resume false starts over
    assert [r["steps"] for r in fresh] == [64]


def test_a_run_reruns_from_its_settings_file_alone_and_repeats_its_csv(tmp_path):
    """The settings a run writes are enough to run it again (one command); on one machine the CSV repeats but for
    its wall-clock seconds, and the settings record the CPU (other CPU kinds may diverge: seeds are the unit)."""
    ppo = load_example("train_ppo")
    first = ppo.Args(task="window-close-v3", mode="sparse", steps=128, eval_freq=64, eval_episodes=1, n_steps=64,
                     batch_size=32, out=tmp_path / "a")
    ppo.train(first)
    settings = tmp_path / "a" / f"{first.run}.json"
    recorded = json.loads(settings.read_text())
    assert recorded["steps"] == 128 and recorded["cpu"].startswith("CPU kind: ") and "out" not in recorded
    again = ppo.parse(["--settings", str(settings), "--out", str(tmp_path / "b")])
    assert again == ppo.Args(**{**dataclasses.asdict(first), "out": tmp_path / "b"})
    ppo.train(again)
    rows = [[{k: v for k, v in r.items() if k != "seconds"} for r in csv_rows(tmp_path / d / f"{first.run}.csv")]
            for d in ("a", "b")]
    assert rows[0] == rows[1] and len(rows[0]) == 2
    committed = Path(__file__).parents[1] / "examples/results/rl-grid/window-close-v3_shaped_s2_x10.json"
    grid_run = ppo.parse(["--settings", str(committed), "--steps", "150000"])  # a committed run, by its file alone
    assert grid_run.mode == "shaped" and grid_run.n_envs == 8 and Path(grid_run.weights).is_dir()
    with pytest.raises(SystemExit):
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps({**recorded, "learning_rate": 1.0}))
        ppo.parse(["--settings", str(bad)])


def csv_rows(path: Path) -> list[dict]:
    import csv

    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("vectorization", ["sync", "async"])
def test_cleanrl_ppo_on_the_vector_wrapper(tiny_weights, vectorization):
    """CleanRL's wrapper stack over PBRSVectorWrapper: episodes finish, their statistics are of the shaped reward."""
    cleanrl = load_example("cleanrl_ppo")
    args = cleanrl.Args(task="window-close-v3", weights=str(tiny_weights), num_envs=2, num_steps=16,
                        total_timesteps=64, num_minibatches=2, update_epochs=1, max_episode_steps=10,
                        vectorization=vectorization)
    result = cleanrl.train(args)
    assert result["steps"] == 64 and len(result["episodes"]) >= 4  # 2 envs x 32 steps, episodes of 10
    returns = [e["return"] for e in result["episodes"]]
    assert all(np.isfinite(returns)) and len(set(returns)) > 1


def test_plot_rl(tmp_path):
    plot = load_example("plot_rl")
    for mode, seed, solved in (("dense", 0, [0.2, 1.0]), ("dense", 1, [0.0, 0.5]), ("sparse", 0, [0.0, 0.0])):
        lines = ["task,mode,seed,scale,steps,solved_fraction,seconds"]
        lines += [f"t,{mode},{seed},1.0,{50_000 * (k + 1)},{s},1" for k, s in enumerate(solved)]
        (tmp_path / f"{mode}{seed}.csv").write_text("\n".join(lines) + "\n")
    runs = plot.load_runs(tmp_path)
    table = "\n".join(plot.summary(runs))
    assert "| dense | 2 | 1/2 | t s0 100k | 1 at 100k |" in table and "| sparse | 1 | 0/1 | - | 1 at 100k |" in table
    per_task = "\n".join(plot.per_task_table(runs))
    assert "| t | s0: 100k, s1: - (100k) | s0: - (100k) |" in per_task
    other = {"dense": [runs["dense"][0]] * 3}  # another grid: 3 dense runs, all solved; no sparse run
    both = "\n".join(plot.comparison_table({"here": runs, "there": other}))
    assert "| t | dense | 1/2 | 3/3 |" in both and "| t | sparse | 0/1 | not run |" in both
    assert "| **all** | dense | **1/2** [0.00, 1.00] | **3/3** [1.00, 1.00] |" in both
    out = plot.plot(runs, tmp_path / "rl.png", "test")
    assert out.stat().st_size > 10_000
    diag = ["steps,states,phi_mean,phi_std,phi_spearman,shaping_mean,env_reward_mean,success_rate"]
    diag += [f"{2048 * (k + 1)},2048,{0.1 * k},0.2,{0.5 - 0.1 * k},0.0,1.0,{0.1 * k}" for k in range(5)]
    (tmp_path / "t_shaped_s0_x10_diagnostics.csv").write_text("\n".join(diag) + "\n")
    assert set(plot.load_runs(tmp_path)) == {"dense", "sparse"}  # diagnostics CSVs are not runs
    figure = plot.plot_diagnostics(tmp_path / "t_shaped_s0_x10_diagnostics.csv", tmp_path / "d.png", "t")
    assert figure.stat().st_size > 10_000
    # a learned run's head trained on the surrogate encoder is labelled so; its settings name the head
    (tmp_path / "t_shaped_s0_x10.csv").write_text("task,mode,seed,scale,steps,solved_fraction,seconds\n"
                                                 "t,shaped,0,10.0,50000,1.0,1\n")
    (tmp_path / "t_shaped_s0_x10.json").write_text(json.dumps({"weights": "rdino-surrogate-v2-s16-64-24task"}))
    assert set(plot.load_runs(tmp_path)) == {"dense", "sparse", "shaped x10, surrogate encoder"}
    (tmp_path / "t_shaped_s0_x10.json").write_text(json.dumps({"weights": None}))
    assert "shaped x10" in plot.load_runs(tmp_path)
    # every learned run's diagnostics beside its outcome: per-episode Spearman 0.5 ... 0.1, mean phi 0 ... 0.4
    diag = plot.learned_diagnostics(tmp_path)
    assert list(diag) == ["t"] and diag["t"][0]["solved_at"] == 50_000
    assert "| t | 0 | 5 | 0.30 / 0.15 | 0.35 | 1.00 | 100% | 50k |" in "\n".join(plot.diagnostics_table(diag, last=2))
    assert plot.plot_learned_diagnostics(diag, tmp_path / "ld.png").stat().st_size > 10_000


def readme_snippets() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


@pytest.mark.parametrize("index", range(len(readme_snippets())))
def test_readme_snippet_runs(index, tmp_path):
    """Each snippet runs as written in a fresh process; lines marked `# tiny:` swap in small numbers."""
    code = readme_snippets()[index]
    code = re.sub(r"^(.*?)=.*# tiny: (.*)$", r"\1= \2", code, flags=re.M)
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, f"snippet {index} failed:\n{code}\n{out.stderr[-3000:]}"


def test_rl_grid_runs_in_parts_and_checks_its_head(tmp_path):
    import json

    grid_mod = load_example("rl_grid")
    grid = json.loads((ROOT / "examples" / "results" / "rl-grid" / "grid.json").read_text())
    order = grid_mod.runs(grid, ["sparse", "dense"])
    assert len(order) == 8 * 3 * 2 and {r["seed"] for r in order[:16]} == {0}  # seed-major: every task first
    (tmp_path / "unfixed.json").write_text(json.dumps({**grid, "heads": {"shaped": None}}))
    with pytest.raises(ValueError, match="fixes no head"):
        grid_mod.run_grid(tmp_path / "unfixed.json", ["shaped"], tmp_path, tmp_path)
    lines, ok = grid_mod.head_table(ROOT / "weights" / "rdino-surrogate-v2-s16-64-24task" / "report.json",
                                    grid["tasks"])
    assert not ok and any(line.startswith("| door-open-v3 |") and line.endswith("| no |") for line in lines)
    # the grid's head meets the criteria only with door-open's tau exempted (its state-only ceiling is ~0.3)
    head = Path(grid_mod.head_path(grid["heads"]["shaped"])) / "report.json"
    assert not grid_mod.head_table(head, grid["tasks"])[1]
    lines, ok = grid_mod.head_table(head, grid["tasks"], grid["tau_exempt"])
    assert ok and list(grid["tau_exempt"]) == ["door-open-v3"]
    assert Path(grid_mod.head_path("rdino-surrogate-v2-s16-64-24task")).is_dir()  # a shipped head by name
    assert grid_mod.head_path("runs/my-head") == "runs/my-head" and grid_mod.head_path(None) is None
    tiny = {**grid, "tasks": ["window-close-v3"], "seeds": [0], "modes": ["sparse"],
            "ppo": {**grid["ppo"], "steps": 64, "eval_freq": 64, "eval_episodes": 1, "n_steps": 32, "n_envs": 2}}
    (tmp_path / "grid.json").write_text(json.dumps(tiny))
    grid_mod.run_grid(tmp_path / "grid.json", ["sparse"], tmp_path / "out", tmp_path / "results")
    copied = tmp_path / "results" / "window-close-v3_sparse_s0.csv"
    assert copied.is_file() and grid_mod.finished(copied, 64)
    mtime = copied.stat().st_mtime
    grid_mod.run_grid(tmp_path / "grid.json", ["sparse"], tmp_path / "out2", tmp_path / "results")  # skipped
    assert copied.stat().st_mtime == mtime and not (tmp_path / "out2").exists()
    # a run cut off mid-way continues on another machine from its committed checkpoint
    longer = {**tiny, "ppo": {**tiny["ppo"], "steps": 128}}
    (tmp_path / "grid.json").write_text(json.dumps(longer))
    assert (tmp_path / "results" / "checkpoints" / "window-close-v3_sparse_s0.zip").is_file()
    grid_mod.run_grid(tmp_path / "grid.json", ["sparse"], tmp_path / "fresh", tmp_path / "results")
    assert [int(r["steps"]) for r in csv_rows(copied)] == [64, 128]  # resumed at 64, not restarted


def test_action_repeat_probe_measures_how_far_the_random_policy_moves_the_label(tmp_path, monkeypatch, capsys):
    probe = load_example("action_repeat_probe")
    flat, ramp = np.full(11, 0.5), np.linspace(0.0, 1.0, 11)
    stats = probe.span_stats([flat, ramp], 0.0, 1.0, 0.01)
    assert stats["min_span"] == 0.0 and stats["median_span"] == 0.5 and stats["trajs_span_ge_0.05"] == 0.5
    assert stats["pairs_ge_min_delta"] == 0.5  # the flat trajectory has no trainable pair, the ramp only
    out = tmp_path / "probe.json"
    monkeypatch.setattr(sys, "argv", ["probe", "--task", "window-close-v3", "--repeats", "1", "10", "--episodes", "2",
                                      "--expert-episodes", "1", "--max-steps", "40", "--out", str(out)])
    probe.main()
    rows = json.loads(out.read_text())["rows"]
    assert [r["action_repeat"] for r in rows] == [1, 10]
    assert all(0.0 <= r["pairs_ge_min_delta"] <= 1.0 and r["min_span"] <= r["median_span"] for r in rows)
    assert "| action repeat |" in capsys.readouterr().out


def test_phi_probe_breaks_the_potential_reward_agreement_down_by_component_and_phase(tmp_path, monkeypatch,
                                                                                     tiny_weights):
    probe = load_example("phi_probe")
    steps = np.arange(10.0)
    success = (steps >= 6).astype(float)
    # phi follows the object's progress and saturates at success; the reward's reach term then falls
    in_place = np.minimum(steps, 6.0) / 6.0
    reward = np.where(success > 0, 10.0 - steps, steps)
    ep = {"phi": in_place.copy(), "reward": reward, "in_place": in_place, "obj_to_target": 1.0 - in_place,
          "tcp_to_obj": np.full(10, 0.1), "grasp": np.full(10, np.nan), "success": success}
    s = probe.episode_summary(ep)
    assert s["first_success"] == 6 and s["success_share"] == 0.4
    assert s["rho_in_place"] == pytest.approx(1.0) and s["rho_neg_obj_to_target"] == pytest.approx(1.0)
    assert s["rho_reward_before_success"] == pytest.approx(1.0)
    assert np.isnan(s["rho_reward_after_success"])  # phi is flat there: no ranking, not a fake zero
    assert np.isnan(s["rho_grasp"]) and np.isnan(s["rho_neg_tcp_to_obj"])
    assert s["phi_high_share"] == 0.4 and s["reward_at_phi_high"] == 2.5  # phi 1 at rewards 4, 3, 2, 1
    # end to end on a tiny shaped run's checkpoint, through the registered id and the head it names
    ppo = load_example("train_ppo")
    results = tmp_path / "results"
    args = ppo.Args(task="window-close-v3", mode="shaped", steps=64, eval_freq=64, eval_episodes=1, n_steps=32,
                    batch_size=32, n_envs=2, out=results, weights=str(tiny_weights))
    ppo.train(args)
    out = tmp_path / "probe"
    argv = ["probe", "--results", str(results), "--runs", args.run, "--episodes", "2", "--max-steps", "12",
            "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    probe.main()
    (run,) = probe.read_traces(out / "traces.csv.gz")
    assert run["checkpoint_steps"] == 64 and run["task"] == "window-close-v3"
    assert [(e["policy"], e["seed"]) for e in run["episodes"]] == [
        ("stochastic", probe.SEED0), ("stochastic", probe.SEED0 + 1),
        ("deterministic", probe.SEED0), ("deterministic", probe.SEED0 + 1)]
    assert all(len(e["trace"]["phi"]) == 12 for e in run["episodes"])
    first, second, det_first = (e["trace"] for e in run["episodes"][:3])
    # two layouts, seeded apart; the same layouts for both policy kinds (one step of a different action apart)
    assert abs(first["tcp_to_obj"][0] - second["tcp_to_obj"][0]) > 0.01, (first["tcp_to_obj"][0],
                                                                          second["tcp_to_obj"][0])
    assert det_first["tcp_to_obj"][0] == pytest.approx(first["tcp_to_obj"][0], abs=0.002)
    md = (out / "phi_probe.md").read_text()
    assert "| stochastic | 2 |" in md and (out / "phi_probe.png").is_file()
    per_episode = (out / "phi_probe_episodes.md").read_text().splitlines()
    assert len(per_episode) == 2 + 4 and f"| stochastic | {probe.SEED0 + 1} |" in per_episode[3]
    with pytest.raises(FileExistsError, match="--from-traces"):
        probe.main()  # never overwrites a probe
    (out / "phi_probe.md").unlink()
    monkeypatch.setattr(sys, "argv", ["probe", "--from-traces", "--out", str(out)])
    probe.main()
    assert (out / "phi_probe.md").read_text() == md  # regenerated from the traces alone
    before = (out / "traces.csv.gz").read_bytes()
    monkeypatch.setattr(sys, "argv", argv + ["--resume"])
    probe.main()  # the run is in the traces already: nothing is probed again
    assert (out / "traces.csv.gz").read_bytes() == before
    # a second run (a copy of the first under another name) is added beside it, the first untouched
    other = args.run.replace("_s0_", "_s5_")
    for f in (p for p in results.rglob(f"{args.run}*") if p.is_file()):
        shutil.copy(f, f.with_name(f.name.replace(args.run, other)))
    argv_both = ["probe", "--results", str(results), "--runs", args.run, other, "--episodes", "2", "--max-steps",
                 "12", "--out", str(out), "--resume"]
    monkeypatch.setattr(sys, "argv", argv_both)
    probe.main()
    first_again, added = probe.read_traces(out / "traces.csv.gz")
    assert first_again["run"] == args.run and added["run"] == other and len(added["episodes"]) == 4
    assert (out / "traces.csv.gz").read_bytes().startswith(before)
    monkeypatch.setattr(sys, "argv", [a if a != "2" else "1" for a in argv_both])
    with pytest.raises(ValueError, match="--episodes 1"):
        probe.main()  # one file holds runs probed alike
    monkeypatch.setattr(sys, "argv", argv[:-1] + [str(tmp_path / "probe7"), "--seed", "7", "--episodes", "1"])
    probe.main()  # the episodes' layouts from --seed (0: the training seeds)
    (run7,) = probe.read_traces(tmp_path / "probe7" / "traces.csv.gz")
    assert [(e["policy"], e["seed"]) for e in run7["episodes"]] == [("stochastic", 7), ("deterministic", 7)]
    sparse = ppo.Args(task="window-close-v3", mode="sparse", steps=32, eval_freq=32, eval_episodes=1,
                      n_steps=32, batch_size=32, out=results)
    ppo.train(sparse)
    with pytest.raises(ValueError, match="pass a shaped run"):
        probe.probe_run(sparse.run, results, 1)


def test_committed_results_name_no_absolute_path():
    import zipfile

    from rewarding_dino_gym.publish import absolute_paths

    for root in (ROOT / "examples" / "results", ROOT / "benchmarks"):
        for f in sorted(root.rglob("*.json")):
            assert absolute_paths(json.loads(f.read_text())) == [], f
    for z in sorted((ROOT / "examples" / "results").rglob("*.zip")):  # SB3 checkpoints: their settings
        assert absolute_paths(json.loads(zipfile.ZipFile(z).read("data"))) == [], z


def test_rl_grid_save_partial_names_the_head_as_the_grid_does(tmp_path, monkeypatch):
    grid_mod = load_example("rl_grid")
    grid = json.loads((ROOT / "examples" / "results" / "rl-grid" / "grid.json").read_text())
    run = "window-close-v3_shaped_s0_x10"
    (tmp_path / "out").mkdir()
    in_flight = {"task": "window-close-v3", "mode": "shaped", "weights": "/some/machine/weights/head"}
    (tmp_path / "out" / f"{run}.json").write_text(json.dumps(in_flight))
    (tmp_path / "out" / f"{run}.csv").write_text("task,steps\nwindow-close-v3,25000\n")
    monkeypatch.setattr(sys, "argv", ["rl_grid", "--save-partial", run, "--out", str(tmp_path / "out"),
                                      "--results", str(tmp_path / "results")])
    grid_mod.main()
    saved = json.loads((tmp_path / "results" / f"{run}.json").read_text())
    assert saved["weights"] == grid["heads"]["shaped"]  # a registry name, not this machine's path
    assert (tmp_path / "results" / f"{run}.csv").is_file()
    # and back onto a fresh machine's --out, for a checkout whose rl_grid.py cannot restore it itself
    (tmp_path / "out" / "checkpoints").mkdir()
    (tmp_path / "out" / "checkpoints" / f"{run}.zip").write_bytes(b"zip")
    grid_mod.save_partial(run, tmp_path / "out", tmp_path / "results")
    monkeypatch.setattr(sys, "argv", ["rl_grid", "--restore-partial", run, "--out", str(tmp_path / "fresh"),
                                      "--results", str(tmp_path / "results")])
    grid_mod.main()
    assert (tmp_path / "fresh" / "checkpoints" / f"{run}.zip").read_bytes() == b"zip"
    assert (tmp_path / "fresh" / f"{run}.csv").read_text() == (tmp_path / "out" / f"{run}.csv").read_text()


def test_train_ppo_resumes_a_run_whose_settings_name_the_shipped_head(tmp_path):
    ppo = load_example("train_ppo")
    name = "rdino-surrogate-v2-s16d4-64m02-24task"
    from rewarding_dino_gym.registration import shipped_or_path

    path = shipped_or_path(name)
    assert Path(path).is_dir() and shipped_or_path("runs/my-head") == "runs/my-head"
    a = ppo.Args(task="window-close-v3", mode="shaped", steps=128, weights=path, out=tmp_path)
    ckpt, csv_path, args_path = tmp_path / "ckpt.zip", tmp_path / "run.csv", tmp_path / "run.json"
    ckpt.write_bytes(b"")
    csv_path.write_text("task,mode,seed,scale,steps,solved_fraction,seconds\nwindow-close-v3,shaped,0,10,64,0.0,1\n")
    saved = {k: v for k, v in dataclasses.asdict(a).items() if k not in ("steps", "out", "resume")}
    args_path.write_text(json.dumps({**saved, "weights": name}))  # as a committed partial run names its head
    assert [r["steps"] for r in ppo._resume_state(a, csv_path, ckpt, args_path)] == [64]
    args_path.write_text(json.dumps({**saved, "weights": "rdino-surrogate-v2-s16-64-24task"}))  # another head
    with pytest.raises(ValueError, match="settings differ"):
        ppo._resume_state(a, csv_path, ckpt, args_path)


def test_pair_kinds_splits_the_reports_own_pairs(tmp_path, noisy_model, tiny_encoder):
    from rewarding_dino_gym.evaluation.evaluate import EvalConfig, evaluate
    from tests.synthetic import write_fake_dataset, write_synthetic_cache

    pk = load_example("pair_kinds")
    ds = write_fake_dataset(tmp_path / "eval", tasks=("drawer-open-v3",), episodes=6, steps=20, size=32,
                            cameras=("gripperPOV", "corner"), seed=1)
    feats = write_synthetic_cache(ds, tiny_encoder, tmp_path / "features")
    report = evaluate(EvalConfig(model=tmp_path, dataset=ds, out=tmp_path / "rep", features=feats,
                                 pairs_per_task=3000), model=noisy_model, progress=False)
    res = pk.run(noisy_model, {"eval": (ds, feats)}, ["drawer-open-v3"], pairs=3000)["eval"][0]
    g = res["groups"]
    task = report["tasks"][0]
    # the same pairs as the report: its accuracy and its policy-then-step baseline, exactly
    assert g["all"]["pairs"] == task["pairs"] and g["all"]["head"] == task["accuracy"]
    assert g["all"]["policy_then_step"] == task["baselines"]["policy_then_step"]
    kinds = [g[k] for k in pk.KINDS if g[k]["pairs"]]
    assert sum(k["pairs"] for k in kinds) == g["all"]["pairs"]
    assert np.isclose(sum(k["pairs"] * k["head"] for k in kinds) / g["all"]["pairs"], g["all"]["head"])
    # the fake expert's reward rises with the step, so the step orders one expert episode exactly
    assert g["expert, same episode"]["policy_then_step"] == 1.0
    assert "| eval | drawer-open-v3: expert vs random |" in pk.markdown({"eval": [res]})


def test_the_rl_grid_tables_in_the_readmes_are_the_committed_csvs():
    plot = load_example("plot_rl")
    runs = plot.load_runs(ROOT / "examples" / "results" / "rl-grid")
    tables = plot.summary(runs) + plot.per_task_table(runs)
    for doc in (ROOT / "README.md", ROOT / "examples" / "results" / "rl-grid" / "README.md"):
        text = doc.read_text()
        missing = [line for line in tables if line not in text]
        assert not missing, f"{doc.name} is stale; regenerate with examples/plot_rl.py --per-task: {missing[:2]}"
