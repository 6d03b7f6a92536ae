"""Multi-process launches (``srun``, ``torchrun``, Lightning's DDP workers): each process knows its
rank from Lightning's cluster environments, and only the first checks and locks the run directory."""

import pytest

from holo.errors import InputError
from holo.train import trainer
from holo.train.trainer import launch_rank, run_dir_lock

LAUNCH_VARS = (
    "SLURM_NTASKS", "SLURM_NTASKS_PER_NODE", "SLURM_PROCID", "SLURM_LOCALID", "SLURM_NODEID", "SLURM_JOB_NAME", "TORCHELASTIC_RUN_ID",
    "RANK", "LOCAL_RANK", "NODE_RANK", "WORLD_SIZE", "GROUP_RANK", "LOCAL_WORLD_SIZE",
)  # fmt: skip
SRUN = {
    "SLURM_NTASKS": "8",
    "SLURM_NTASKS_PER_NODE": "4",
    "SLURM_PROCID": "5",
    "SLURM_LOCALID": "1",
    "SLURM_NODEID": "1",
    "SLURM_JOB_NAME": "holo",
}
TORCHRUN = {
    "TORCHELASTIC_RUN_ID": "job", "RANK": "3", "LOCAL_RANK": "1", "GROUP_RANK": "1", "WORLD_SIZE": "4",
    "LOCAL_WORLD_SIZE": "2",
}  # fmt: skip


@pytest.fixture
def clean_env(monkeypatch):
    for k in LAUNCH_VARS:
        monkeypatch.delenv(k, raising=False)
    return monkeypatch


@pytest.mark.parametrize(
    ("env", "rank"),
    [
        ({}, 0),
        (SRUN, 5),
        ({**SRUN, "SLURM_PROCID": "0"}, 0),
        ({**SRUN, "SLURM_JOB_NAME": "bash", "LOCAL_RANK": "1"}, 1),  # an interactive allocation: not srun's
        (TORCHRUN, 3),
        ({"LOCAL_RANK": "1", "NODE_RANK": "0"}, 1),  # a worker of Lightning's own DDP launcher
        ({"NODE_RANK": "2"}, 2),
    ],
)
def test_the_rank_of_each_kind_of_launch(clean_env, env, rank):
    for k, v in env.items():
        clean_env.setenv(k, v)
    assert launch_rank() == rank


def test_only_the_first_process_of_a_launch_locks_the_run_directory(clean_env, tmp_path, synth_root):
    from holo_testing import synth_config

    cfg = synth_config(synth_root)
    clean_env.setattr(trainer, "_train", lambda cfg, run_dir, resume: run_dir / "checkpoints" / "last.ckpt")
    with run_dir_lock(tmp_path / "run"):  # the first process holds it, training
        for k, v in SRUN.items():
            clean_env.setenv(k, v)
        assert trainer.train(cfg, tmp_path / "run").name == "last.ckpt"  # rank 5 shares the directory
        clean_env.setenv("SLURM_PROCID", "0")
        with pytest.raises(InputError, match="another training is running"):
            trainer.train(cfg, tmp_path / "run")
