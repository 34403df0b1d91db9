"""The research probes: phi_probe, action_repeat_probe, pair_kinds, tau_ceiling, pick_cube_views (tiny settings)."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from research import action_repeat_probe, pair_kinds, phi_probe, pick_cube_views, ppo, prompt_swap, tau_ceiling
from rewarding_dino_gym.evaluation.evaluate import EvalConfig, evaluate
from tests.synthetic import write_fake_dataset, write_synthetic_cache

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "research" / "results"


def test_action_repeat_probe_measures_how_far_the_random_policy_moves_the_label(tmp_path, monkeypatch, capsys):
    flat, ramp = np.full(11, 0.5), np.linspace(0.0, 1.0, 11)
    stats = action_repeat_probe.span_stats([flat, ramp], 0.0, 1.0, 0.01)
    assert stats["min_span"] == 0.0 and stats["median_span"] == 0.5 and stats["trajs_span_ge_0.05"] == 0.5
    assert stats["pairs_ge_min_delta"] == 0.5  # the flat trajectory has no trainable pair, the ramp only
    out = tmp_path / "action_repeat_probe.json"
    monkeypatch.setattr(sys, "argv", ["probe", "--task", "window-close-v3", "--repeats", "1", "10", "--episodes", "2",
                                      "--expert-episodes", "1", "--max-steps", "40", "--out", str(out)])
    action_repeat_probe.main()
    rows = json.loads(out.read_text())["rows"]
    assert [r["action_repeat"] for r in rows] == [1, 10]
    assert all(0.0 <= r["pairs_ge_min_delta"] <= 1.0 and r["min_span"] <= r["median_span"] for r in rows)
    assert "| action repeat |" in capsys.readouterr().out


def test_phi_probe_breaks_the_potential_reward_agreement_down_by_component_and_phase(tmp_path, monkeypatch,
                                                                                     tiny_weights):
    steps = np.arange(10.0)
    success = (steps >= 6).astype(float)
    # phi follows the object's progress and saturates at success; the reward's reach term then falls
    in_place = np.minimum(steps, 6.0) / 6.0
    reward = np.where(success > 0, 10.0 - steps, steps)
    ep = {"phi": in_place.copy(), "reward": reward, "in_place": in_place, "obj_to_target": 1.0 - in_place,
          "tcp_to_obj": np.full(10, 0.1), "grasp": np.full(10, np.nan), "success": success}
    s = phi_probe.episode_summary(ep)
    assert s["first_success"] == 6 and s["success_share"] == 0.4
    assert s["rho_in_place"] == pytest.approx(1.0) and s["rho_neg_obj_to_target"] == pytest.approx(1.0)
    assert s["rho_reward_before_success"] == pytest.approx(1.0)
    assert np.isnan(s["rho_reward_after_success"])  # phi is flat there: no ranking, not a fake zero
    assert np.isnan(s["rho_grasp"]) and np.isnan(s["rho_neg_tcp_to_obj"])
    assert s["phi_high_share"] == 0.4 and s["reward_at_phi_high"] == 2.5  # phi 1 at rewards 4, 3, 2, 1
    # end to end on a tiny shaped run's checkpoint, through the registered id and the head it names
    results = tmp_path / "results"
    args = ppo.Args(task="window-close-v3", mode="shaped", steps=64, eval_freq=64, eval_episodes=1, n_steps=32,
                    batch_size=32, n_envs=2, out=results, weights=str(tiny_weights))
    ppo.train(args)
    out = tmp_path / "probe"
    argv = ["probe", "--results", str(results), "--runs", args.run, "--episodes", "2", "--max-steps", "12",
            "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    phi_probe.main()
    (run,) = phi_probe.read_traces(out / "traces.csv.gz")
    assert run["checkpoint_steps"] == 64 and run["task"] == "window-close-v3"
    assert [(e["policy"], e["seed"]) for e in run["episodes"]] == [
        ("stochastic", phi_probe.SEED0), ("stochastic", phi_probe.SEED0 + 1),
        ("deterministic", phi_probe.SEED0), ("deterministic", phi_probe.SEED0 + 1)]
    assert all(len(e["trace"]["phi"]) == 12 for e in run["episodes"])
    first, second, det_first = (e["trace"] for e in run["episodes"][:3])
    # two layouts, seeded apart; the same layouts for both policy kinds (one step of a different action apart)
    assert abs(first["tcp_to_obj"][0] - second["tcp_to_obj"][0]) > 0.01, (first["tcp_to_obj"][0],
                                                                          second["tcp_to_obj"][0])
    assert det_first["tcp_to_obj"][0] == pytest.approx(first["tcp_to_obj"][0], abs=0.002)
    md = (out / "phi_probe.md").read_text()
    assert "| stochastic | 2 |" in md and (out / "phi_probe.png").is_file()
    per_episode = (out / "phi_probe_episodes.md").read_text().splitlines()
    assert len(per_episode) == 2 + 4 and f"| stochastic | {phi_probe.SEED0 + 1} |" in per_episode[3]
    with pytest.raises(FileExistsError, match="--from-traces"):
        phi_probe.main()  # never overwrites a probe
    (out / "phi_probe.md").unlink()
    monkeypatch.setattr(sys, "argv", ["probe", "--from-traces", "--out", str(out)])
    phi_probe.main()
    assert (out / "phi_probe.md").read_text() == md  # regenerated from the traces alone
    before = (out / "traces.csv.gz").read_bytes()
    monkeypatch.setattr(sys, "argv", argv + ["--resume"])
    phi_probe.main()  # the run is in the traces already: nothing is probed again
    assert (out / "traces.csv.gz").read_bytes() == before
    # a second run (a copy of the first under another name) is added beside it, the first untouched
    other = args.run.replace("_s0_", "_s5_")
    for f in (p for p in results.rglob(f"{args.run}*") if p.is_file()):
        shutil.copy(f, f.with_name(f.name.replace(args.run, other)))
    argv_both = ["probe", "--results", str(results), "--runs", args.run, other, "--episodes", "2", "--max-steps",
                 "12", "--out", str(out), "--resume"]
    monkeypatch.setattr(sys, "argv", argv_both)
    phi_probe.main()
    first_again, added = phi_probe.read_traces(out / "traces.csv.gz")
    assert first_again["run"] == args.run and added["run"] == other and len(added["episodes"]) == 4
    assert (out / "traces.csv.gz").read_bytes().startswith(before)
    monkeypatch.setattr(sys, "argv", [a if a != "2" else "1" for a in argv_both])
    with pytest.raises(ValueError, match="--episodes 1"):
        phi_probe.main()  # one file holds runs probed alike
    monkeypatch.setattr(sys, "argv", argv[:-1] + [str(tmp_path / "probe7"), "--seed", "7", "--episodes", "1"])
    phi_probe.main()  # the episodes' layouts from --seed (0: the training seeds)
    (run7,) = phi_probe.read_traces(tmp_path / "probe7" / "traces.csv.gz")
    assert [(e["policy"], e["seed"]) for e in run7["episodes"]] == [("stochastic", 7), ("deterministic", 7)]
    sparse = ppo.Args(task="window-close-v3", mode="sparse", steps=32, eval_freq=32, eval_episodes=1,
                      n_steps=32, batch_size=32, out=results)
    ppo.train(sparse)
    with pytest.raises(ValueError, match="pass a shaped run"):
        phi_probe.probe_run(sparse.run, results, 1)



def test_phi_probe_scores_the_same_states_with_another_head(tmp_path, monkeypatch, tiny_weights):
    """--weights scores a run's policy with another head: the policy acts on the state and its sampling is seeded,
    so both probes hold the same states (equal reward traces, stochastic episodes too) with the two heads' φ, which
    --against sets side by side; one output folder never mixes two heads."""
    import torch

    from rewarding_dino_gym.model.reward_model import RewardModel

    other = tmp_path / "other-head"
    model = RewardModel.from_pretrained(tiny_weights)
    with torch.no_grad():
        for w in model.head.parameters():
            w.add_(0.5 * torch.randn(w.shape, generator=torch.Generator().manual_seed(3)))
    model.save_pretrained(other)
    results = tmp_path / "results"
    args = ppo.Args(task="window-close-v3", mode="shaped", steps=64, eval_freq=64, eval_episodes=1, n_steps=32,
                    batch_size=32, n_envs=2, out=results, weights=str(tiny_weights))
    ppo.train(args)
    base = ["probe", "--results", str(results), "--runs", args.run, "--episodes", "2", "--max-steps", "10"]
    monkeypatch.setattr(sys, "argv", base + ["--out", str(tmp_path / "own")])
    phi_probe.main()
    monkeypatch.setattr(sys, "argv", base + ["--out", str(tmp_path / "swap"), "--weights", str(other),
                                             "--against", str(tmp_path / "own")])
    phi_probe.main()
    (own,), (swap,) = (phi_probe.read_traces(tmp_path / d / "traces.csv.gz") for d in ("own", "swap"))
    for a, b in zip(own["episodes"], swap["episodes"]):
        assert np.array_equal(a["trace"]["reward"], b["trace"]["reward"]), a["policy"]  # the same states
        assert not np.array_equal(a["trace"]["phi"], b["trace"]["phi"])  # scored by another head
    heads = (tmp_path / "swap" / "phi_probe_heads.md").read_text()
    assert f"| {args.run} (0k) | stochastic | 2 |" in heads and f"| {args.run} (0k) | deterministic | 2 |" in heads
    assert json.loads((tmp_path / "swap" / "probe.json").read_text()) == {"weights": str(other)}
    assert json.loads((tmp_path / "own" / "probe.json").read_text()) == {"weights": None}
    monkeypatch.setattr(sys, "argv", base + ["--out", str(tmp_path / "swap"), "--resume"])
    with pytest.raises(ValueError, match="--weights"):
        phi_probe.main()

def test_pair_kinds_splits_the_reports_own_pairs(tmp_path, noisy_model, tiny_encoder):
    ds = write_fake_dataset(tmp_path / "eval", tasks=("drawer-open-v3",), episodes=6, steps=20, size=32,
                            cameras=("gripperPOV", "corner"), seed=1)
    feats = write_synthetic_cache(ds, tiny_encoder, tmp_path / "features")
    report = evaluate(EvalConfig(model=tmp_path, dataset=ds, out=tmp_path / "rep", features=feats,
                                 pairs_per_task=3000), model=noisy_model, progress=False)
    res = pair_kinds.run(noisy_model, {"eval": (ds, feats)}, ["drawer-open-v3"], pairs=3000)["eval"][0]
    g = res["groups"]
    task = report["tasks"][0]
    # the same pairs as the report: its accuracy and its policy-then-step baseline, exactly
    assert g["all"]["pairs"] == task["pairs"] and g["all"]["head"] == task["accuracy"]
    assert g["all"]["policy_then_step"] == task["baselines"]["policy_then_step"]
    kinds = [g[k] for k in pair_kinds.KINDS if g[k]["pairs"]]
    assert sum(k["pairs"] for k in kinds) == g["all"]["pairs"]
    assert np.isclose(sum(k["pairs"] * k["head"] for k in kinds) / g["all"]["pairs"], g["all"]["head"])
    # the fake expert's reward rises with the step, so the step orders one expert episode exactly
    assert g["expert, same episode"]["policy_then_step"] == 1.0
    assert "| eval | drawer-open-v3: expert vs random |" in pair_kinds.markdown({"eval": [res]})


@pytest.mark.parametrize("script, table", [(pair_kinds, "rl-grid/head-candidates/pair_kinds"),
                                           (tau_ceiling, "rl-grid/head-candidates/tau_ceiling"),
                                           (tau_ceiling, "robosuite/tau_ceiling")])
def test_the_committed_tables_regenerate_from_their_json(script, table, tmp_path, capsys):
    """``--from-json``: the committed table from the committed measurement alone (no datasets needed)."""
    script.main(["--from-json", str(RESULTS / f"{table}.json"), "--out", str(tmp_path / "t")])
    assert (tmp_path / "t.md").read_text() == (RESULTS / f"{table}.md").read_text()
    assert (RESULTS / f"{table}.md").read_text() in capsys.readouterr().out
    with pytest.raises(SystemExit):
        script.main(["--out", str(tmp_path / "t")])  # neither datasets nor a JSON: refused, not a crash


def test_pick_cube_views_draws_the_expert_episode(tmp_path):
    out = pick_cube_views.main(["--out", str(tmp_path / "views.png"), "--size", "32", "--steps", "0", "3"])
    assert out == tmp_path / "views.png" and out.stat().st_size > 5_000
    shots = pick_cube_views.expert_shots([0, 3], 32, 0)
    assert sorted(shots) == [0, 3] and all(len(views) == 2 and views[0].shape == (32, 32, 3)
                                           for views, _, _ in shots.values())
    assert not np.array_equal(shots[0][0][0], shots[3][0][0])  # the gripper camera moves with the expert


def test_feature_probe_finds_the_reward_where_the_tokens_hold_it(tmp_path, tiny_encoder):
    from research import feature_probe
    from rewarding_dino_gym.collect.dataset import Dataset

    roots = {}
    for name, seed in (("train", 0), ("eval", 1)):
        ds = write_fake_dataset(tmp_path / name, tasks=("drawer-open-v3",), episodes=24, steps=20, size=32,
                                cameras=("gripperPOV", "corner"), seed=seed)
        write_synthetic_cache(ds, tiny_encoder, ds / "features")  # one "encoder": the reward's angle, same axes
        roots[name] = Dataset(ds)
    row = feature_probe.probe_task(roots["train"], roots["eval"], "drawer-open-v3")
    assert row["token_probe"] > 0.95 > max(row["baselines"].values())  # read off the tokens, on new episodes
    assert row["state_regressor"] < 0.7  # the fake state is noise: nothing to find there
    assert row["pairs"] > 1000 and row["ridge_alpha"] in feature_probe.ALPHAS
    assert "| drawer-open-v3 |" in "\n".join(feature_probe.table([row]))


def test_prompt_swap_tells_a_head_that_ignores_the_goal_from_one_that_reads_it(tmp_path, noisy_model, tiny_encoder):
    import torch

    tasks = ("door-lock-v3", "door-unlock-v3")
    ds = write_fake_dataset(tmp_path / "eval", tasks=tasks, episodes=6, steps=20, size=32,
                            cameras=("gripperPOV", "corner"), seed=1)
    feats = write_synthetic_cache(ds, tiny_encoder, tmp_path / "features")
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():  # a FiLM generator that moves gamma and beta by O(1): a head that reads the goal
        film = noisy_model.head.film.net[-1]
        film.weight.copy_(torch.randn(film.weight.shape, generator=g))
    reads = prompt_swap.run(noisy_model, {"eval": (ds, feats)}, *tasks, pairs=2000)
    kinds = pair_kinds.run(noisy_model, {"eval": (ds, feats)}, [tasks[0]], pairs=2000)["eval"][0]["groups"]["all"]
    split = reads["splits"]["eval"]
    first = next(iter(split["accuracy"].values()))
    # the same pairs as pair_kinds (and so as the report), scored under the task's first prompt
    assert split["pairs"] == kinds["pairs"] and first["all"] == kinds["head"]
    assert [v["prompt_of"] for v in split["accuracy"].values()] == [tasks[0]] * 4 + [tasks[1]] * 4
    assert split["spearman_own_vs_other"] < 0.95
    # a FiLM generator that outputs zeros is the unconditioned head: every prompt scores the frames alike
    with torch.no_grad():
        noisy_model.head.film.net[-1].weight.zero_()
        noisy_model.head.film.net[-1].bias.zero_()
    deaf = prompt_swap.run(noisy_model, {"eval": (ds, feats)}, *tasks, pairs=2000)["splits"]["eval"]
    assert deaf["spearman_own_vs_other"] == pytest.approx(1.0)
    assert len({v["all"] for v in deaf["accuracy"].values()}) == 1
    sim = reads["similarity"]
    assert -1.0 <= sim["goal_embedding_across_tasks"] <= 1.0 and -1.0 <= sim["film_across_tasks"] <= 1.0
    out = tmp_path / "swap"
    prompt_swap.main([str(tmp_path / "none"), "--from-json", str(_write(out, tasks, reads)), "--out", str(out)])
    assert "| eval | lock the door | door-lock-v3 |" in out.with_suffix(".md").read_text()


def _write(out: Path, tasks: tuple[str, str], results: dict) -> Path:
    path = out.with_suffix(".json")
    path.write_text(json.dumps({"task": tasks[0], "other": tasks[1], "results": results}))
    return path
