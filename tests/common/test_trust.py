"""A head or a dataset is data: the code its task specs name runs only with trust_remote_code (trust.py)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import pytest

from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.common.trust import UntrustedCodeError, contained
from rewarding_dino_gym.registration import register_head_tasks
from rewarding_dino_gym.tasks.catalogue import catalogue, get_task, metaworld_spec
from rewarding_dino_gym.tasks.spec import TaskSpec
from tests.synthetic import write_fake_dataset

HEAD = Path(__file__).parents[2] / "weights" / "rdino-surrogate-v2-s16d4-64m02-24task"


def evil_spec(marker: Path) -> dict:
    """The issue's spec: its env factory is os.system, called with the record's own command."""
    return {"name": "evil", "env": "os:system", "env_kwargs": {"command": f"touch {marker}"}, "prompts": ["x"],
            "seed_kwarg": None, "cameras": ["gripperPOV", "corner"]}


@pytest.fixture()
def evil_head(tmp_path) -> Path:
    head = tmp_path / "head"
    head.mkdir()
    shutil.copy(HEAD / "head.safetensors", head)
    config = json.loads((HEAD / "config.json").read_text())
    config["training"]["task_specs"] = {"evil": evil_spec(tmp_path / "PWNED")}
    (head / "config.json").write_text(json.dumps(config))
    return head


def test_a_heads_recorded_code_runs_nothing_by_default(evil_head, tmp_path):
    with pytest.raises(UntrustedCodeError, match=r"env='os:system'.*the head .*head.*config.json.*"
                                                 r"trust_remote_code=True \(CLI: --trust-remote-code\)"):
        register_head_tasks(evil_head)
    assert not (tmp_path / "PWNED").exists() and "RewardingDINO/evil-v0" not in gym.registry
    # the head's own training record holds the spec as untrusted data too
    from rewarding_dino_gym.model.reward_model import RewardModelConfig

    record = RewardModelConfig.from_dict(json.loads((evil_head / "config.json").read_text())).training
    with pytest.raises(UntrustedCodeError, match="os:system"):
        record.task_specs["evil"].make_env()
    assert not (tmp_path / "PWNED").exists()


def test_from_pretrained_runs_nothing_and_trusts_only_on_request(evil_head, tmp_path, text_encoder):
    from rewarding_dino_gym.model.reward_model import RewardModel

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = RewardModel.from_pretrained(evil_head, text_encoder=text_encoder)
        trusted = RewardModel.from_pretrained(evil_head, text_encoder=text_encoder, trust_remote_code=True)
    with pytest.raises(UntrustedCodeError, match=r"env='os:system' comes from the head .*head"):
        model.config.training.task_specs["evil"].make_env()
    assert not (tmp_path / "PWNED").exists()
    with pytest.raises(AttributeError, match="'int' object"):
        trusted.config.training.task_specs["evil"].make_env()
    assert (tmp_path / "PWNED").exists()


def test_with_trust_remote_code_a_head_behaves_as_before(evil_head, tmp_path):
    assert register_head_tasks(evil_head, trust_remote_code=True) == ["RewardingDINO/evil-v0"]
    with pytest.raises(AttributeError, match="'int' object has no attribute 'reset'"):
        get_task("evil").make_env()  # os.system ran and returned its exit status
    assert (tmp_path / "PWNED").exists()


def test_a_datasets_recorded_code_runs_nothing_by_default(tmp_path):
    root = write_fake_dataset(tmp_path / "ds", tasks=("drawer-open-v3",), episodes=2, steps=4)
    meta = json.loads((root / "dataset.json").read_text())
    (root / "dataset.json").write_text(json.dumps({**meta, "task_specs": {"evil": evil_spec(tmp_path / "PWNED")}}))
    spec = Dataset(root).task_spec("evil")
    assert spec.prompts == ("x",)  # the data reads as before
    with pytest.raises(UntrustedCodeError, match=r"env='os:system'.*the dataset .*ds.*dataset.json"):
        spec.make_env()
    assert not (tmp_path / "PWNED").exists()
    with pytest.raises(AttributeError, match="'int' object"):
        Dataset(root, trust_remote_code=True).task_spec("evil").make_env()
    assert (tmp_path / "PWNED").exists()


def test_a_record_cannot_declare_itself_trusted(tmp_path):
    with pytest.raises(ValueError, match=r"unknown task-spec field\(s\) \['origin', 'trusted'\]"):
        TaskSpec.from_record({**evil_spec(tmp_path / "x"), "trusted": True, "origin": None}, "a file")
    assert "trusted" not in metaworld_spec("drawer-open-v3").to_dict()


@pytest.mark.parametrize("field, value", [
    ("env", "metaworld:Meta-World/MT1"),  # a module prefix is imported by gym.make
    ("success", "os:getcwd"), ("label", "os:getcwd"), ("tcp", "os:getcwd"), ("expert", "os:getcwd"),
    ("expert", "sb3:PPO:policy.zip"),  # SB3's loader unpickles the zip's objects
])
def test_every_field_that_names_code_is_refused_from_an_artefact(field, value):
    record = {**metaworld_spec("drawer-open-v3").to_dict(), "name": "mine", field: value}
    with pytest.raises(UntrustedCodeError, match=f"task 'mine': {field}="):
        TaskSpec.from_record(record, "a file").check_trusted()
    TaskSpec.from_record(record, "a file", trust_remote_code=True).check_trusted()
    TaskSpec.from_dict(record).check_trusted()  # the user's own dict


def test_the_packages_own_tasks_resolve_from_any_artefact():
    for spec in catalogue().values():  # Meta-World and pick-cube
        TaskSpec.from_record({**spec.to_dict(), "name": f"{spec.name}-copy"}, "a file").check_trusted()
    from rewarding_dino_gym.tasks.robosuite_envs import PROMPTS, task_spec

    for task in PROMPTS:
        TaskSpec.from_record(task_spec(task).to_dict(), "a file").check_trusted()
    gym_id = TaskSpec.from_record({"name": "cart", "env": "CartPole-v1", "prompts": ["balance"]}, "a file")
    gym_id.check_trusted()
    assert gym_id.make_env(seed=0).spec.id == "CartPole-v1"  # a registered gymnasium id needs no trust


def test_recorded_paths_stay_inside_the_artefact(tmp_path):
    root = write_fake_dataset(tmp_path / "ds", tasks=("drawer-open-v3",), episodes=1, steps=4)
    assert contained(root, "shards/a.npz", "x") == root / "shards" / "a.npz"
    for bad in ("../outside.npz", "/etc/passwd", "shards/../../x.npz"):
        with pytest.raises(ValueError, match="leaves"):
            contained(root, bad, "stats.json shard path")
    stats = json.loads((root / "stats.json").read_text())
    stats["shards"][0][2] = "../../elsewhere.npz"
    (root / "stats.json").write_text(json.dumps(stats))
    with pytest.raises(ValueError, match=r"stats.json shard path '../../elsewhere.npz' leaves"):
        Dataset(root)


def test_a_bad_task_file_fails_in_one_line_before_anything_is_written(tmp_path):
    from tests.tasks.test_task_spec import POINT

    out = tmp_path / "data"
    for bad, match in [({"env": "NoSuchEnv-v9"}, "env='NoSuchEnv-v9' is neither an import path"),
                       ({"env": "tests.fake_envs:NoSuchEnv"}, "has no attribute 'NoSuchEnv'"),
                       ({"success": "info:"}, "names no info key"),
                       ({"cameras": ["gripperPOV", ""]}, "must be camera names"),
                       ({"expert": "sb3:PPO:missing.zip"}, "no saved model at that path")]:
        f = tmp_path / "task.json"
        f.write_text(json.dumps({**POINT, **bad}))
        res = subprocess.run([sys.executable, "-m", "rewarding_dino_gym.cli", "collect", "--task-files", str(f),
                              "--out", str(out)], capture_output=True, text=True, timeout=120)
        assert res.returncode == 2, res.stderr[-2000:]
        assert res.stderr.strip().splitlines()[-1].startswith("rdino collect: error: task file"), res.stderr
        assert match in res.stderr and "Traceback" not in res.stderr
        assert not out.exists()


def test_registry_entries_and_checksummed_names_stay_inside_their_folder(tmp_path):
    from rewarding_dino_gym.common.checksums import mismatched
    from rewarding_dino_gym.hub.registry import entry_dir

    (tmp_path / "sub").mkdir()
    (tmp_path / "outside.bin").write_bytes(b"x")
    with pytest.raises(ValueError, match="checksummed file '../outside.bin' leaves"):
        mismatched(tmp_path / "sub", {"../outside.bin": "0" * 64})  # a pushed head's registry_entry.json
    with pytest.raises(ValueError, match="registry.json model path '/etc' leaves"):
        entry_dir(tmp_path, {"path": "/etc"})
    assert entry_dir(tmp_path, {"path": "sub"}) == tmp_path / "sub"
