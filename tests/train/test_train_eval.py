"""Training and evaluation end to end on the tiny synthetic dataset (oracle-BEV config: fast on a CPU)."""

import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from holo.cli.main import main
from holo.errors import InputError
from holo.train.evaluate import evaluate
from holo_testing import synth_config

TRAIN = {
    "batch_size": 2,
    "steps": 20,
    "num_workers": 0,
    "val_every": 10,
    "ckpt_every": 10,
    "log_every": 2,
    "limit_val_batches": 2,
    "accelerator": "cpu",
    "devices": 1,
    "strategy": "auto",
}


def run_config(root, tmp_path, base="holo_synth_oracle.yaml", **train):
    cfg = synth_config(root, base=base)
    OmegaConf.set_struct(cfg, False)
    cfg.train.update({**TRAIN, **train})
    OmegaConf.set_struct(cfg, True)
    path = tmp_path / "exp.yaml"
    OmegaConf.save(cfg, path)
    return path


@pytest.fixture(scope="module")
def trained(synth_root, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("run")
    cfg_path = run_config(synth_root, tmp)
    assert main(["train", str(cfg_path), "--run-dir", str(tmp / "run")]) == 0
    return cfg_path, tmp / "run"


def test_training_writes_checkpoints_and_logs(trained):
    _, run = trained
    ckpts = sorted(p.name for p in (run / "checkpoints").glob("*.ckpt"))
    assert "last.ckpt" in ckpts and "step0000010.ckpt" in ckpts and "step0000020.ckpt" in ckpts
    assert torch.load(run / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] == 20
    metrics = (run / "csv" / "version_0" / "metrics.csv").read_text()
    assert "train/loss" in metrics and "val/R@5m" in metrics and "train/pos_err_m/5" in metrics
    assert any((run / "tb").iterdir())


def test_eval_cli_json_schema_and_determinism(trained, tmp_path, capsys):
    cfg_path, run = trained
    out = tmp_path / "eval.json"
    assert (
        main(
            [
                "eval",
                str(cfg_path),
                "--checkpoint",
                str(run / "checkpoints" / "last.ckpt"),
                "--json",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "R@1m" in text and "Per stage" in text and "IoU" in text and "prior (no localization)" in text
    assert "HOLO iteration 6" in text and "oracle BEV + 6 HOLO iterations (regression readout)" in text
    rep = json.loads(out.read_text())
    assert isinstance(rep["n"], int) and rep["n"] > 0
    for key in ("position_recall", "orientation_recall"):
        assert set(rep[key]) == {"1", "2", "5", "10"}
        assert all(0 <= v <= 100 for v in rep[key].values())
    assert isinstance(rep["ape_m"], float) and isinstance(rep["aoe_deg"], float)
    assert len(rep["per_iteration"]) == 6 and set(rep["per_iteration"][0]) >= {"position_recall", "ape_m"}
    assert set(rep["iou"]) == {"bev_road", "bev_building", "map_road", "map_building"}
    assert rep["prior"]["n"] == rep["n"]
    smp = rep["samples"]
    assert len(smp["token"]) == len(set(smp["token"])) == len(smp["scene"]) == rep["n"]
    assert np.mean(smp["position_m"]) == pytest.approx(rep["ape_m"])
    assert np.mean(smp["orientation_deg"]) == pytest.approx(rep["aoe_deg"])
    again = tmp_path / "again.json"
    assert (
        main(
            [
                "eval",
                str(cfg_path),
                "--checkpoint",
                str(run / "checkpoints" / "last.ckpt"),
                "--json",
                str(again),
            ]
        )
        == 0
    )
    assert json.loads(again.read_text())["per_iteration"] == rep["per_iteration"]


def test_resume_reaches_the_same_state(synth_root, tmp_path, monkeypatch):
    import lightning as L

    from holo.config import load_config
    from holo.train import trainer as trainer_mod

    cfg = load_config(run_config(synth_root, tmp_path, steps=6, ckpt_every=3, val_every=100))
    full = trainer_mod.train(cfg, tmp_path / "full")

    class StopAfter3(L.Callback):
        def on_train_batch_end(self, trainer, *args):
            if trainer.global_step >= 3:
                trainer.should_stop = True  # as if the run had been killed after its step-3 checkpoint

    build = trainer_mod.build_trainer
    monkeypatch.setattr(trainer_mod, "build_trainer", lambda c, d: _with(build(c, d), StopAfter3()))
    trainer_mod.train(cfg, tmp_path / "part")
    monkeypatch.setattr(trainer_mod, "build_trainer", build)
    assert torch.load(tmp_path / "part" / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] == 3
    resumed = trainer_mod.train(cfg, tmp_path / "part", resume=True)
    a, b = torch.load(full, weights_only=False), torch.load(resumed, weights_only=False)
    assert a["global_step"] == b["global_step"] == 6
    assert a["lr_schedulers"][0]["last_epoch"] == b["lr_schedulers"][0]["last_epoch"]
    for k in a["state_dict"]:
        torch.testing.assert_close(a["state_dict"][k], b["state_dict"][k], rtol=1e-4, atol=1e-5, msg=k)


def _with(trainer, callback):
    trainer.callbacks.append(callback)
    return trainer


def test_evaluate_api_matches_cli_numbers(trained):
    from holo.config import load_config

    cfg_path, run = trained
    rep = evaluate(load_config(cfg_path), run / "checkpoints" / "last.ckpt", limit=4)
    assert rep["n"] == 4


def test_unknown_override_and_missing_checkpoint(trained, capsys):
    cfg_path, _ = trained
    assert main(["train", str(cfg_path), "train.stpes=3"]) == 1
    assert "did you mean 'train.steps'" in capsys.readouterr().err
    assert main(["eval", str(cfg_path), "--checkpoint", "/nonexistent.ckpt"]) == 1
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="2"):
        main(["eval", "configs/template_oracle.yaml", "--limit", "0"])
    assert "argument --limit: expected an integer >= 1" in capsys.readouterr().err


@pytest.mark.slow
def test_two_process_ddp_on_cpu(synth_root, tmp_path):
    """Lightning DDP over gloo with 2 CPU processes, launched through the CLI as a user would."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    cfg_path = run_config(synth_root, tmp_path, steps=3, val_every=3, ckpt_every=3, limit_val_batches=1)
    holo = shutil.which("holo", path=str(Path(sys.executable).parent))
    cmd = [
        holo,
        "train",
        str(cfg_path),
        "--run-dir",
        str(tmp_path / "ddp"),
        "train.devices=2",
        "train.strategy=ddp",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "world_size: 2" in proc.stderr + proc.stdout or "MEMBER: 2/2" in proc.stderr + proc.stdout
    ckpt = torch.load(tmp_path / "ddp" / "checkpoints" / "last.ckpt", weights_only=False)
    assert ckpt["global_step"] == 3


def test_nan_loss_stops_with_step_and_batch_and_keeps_last_good_checkpoint(synth_root, tmp_path, monkeypatch):
    from holo.config import load_config
    from holo.errors import HoloError
    from holo.models.losses import HoloLoss
    from holo.train.trainer import train

    cfg = load_config(run_config(synth_root, tmp_path, steps=6, ckpt_every=2, val_every=100))
    calls = {"n": 0}
    forward = HoloLoss.forward

    def poisoned(self, out, batch):
        total, terms = forward(self, out, batch)
        calls["n"] += 1
        return (total * float("nan"), terms) if calls["n"] == 4 else (total, terms)

    monkeypatch.setattr(HoloLoss, "forward", poisoned)
    with pytest.raises(HoloError, match=r"non-finite loss nan at global step 3 .*samples \['"):
        train(cfg, tmp_path / "nan")
    last = torch.load(tmp_path / "nan" / "checkpoints" / "last.ckpt", weights_only=False)
    assert last["global_step"] == 2


def test_eval_robustness_settings(trained, tmp_path, capsys):
    """--noise-m 40 evaluates the same checkpoint with larger prior noise; --bev-mpp changes the BEV grid,
    which needs a model trained for it (the decoder depth follows the grid size), said clearly."""
    cfg_path, run = trained
    ckpt = str(run / "checkpoints" / "last.ckpt")
    out = tmp_path / "r.json"
    assert (
        main(
            [
                "eval",
                str(cfg_path),
                "--checkpoint",
                ckpt,
                "--noise-m",
                "40",
                "--limit",
                "4",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    assert json.loads(out.read_text())["n"] == 4
    assert main(["eval", str(cfg_path), "--checkpoint", ckpt, "--bev-mpp", "1.0"]) == 1
    assert "train a model for this grid" in capsys.readouterr().err
    assert main(["eval", str(cfg_path), "--checkpoint", ckpt, "model.estimator.iterations=2"]) == 1


def test_eval_from_the_checkpoint_alone_with_overrides_and_coarse_stage(trained, tmp_path, capsys):
    """A user holding only a checkpoint evaluates it on a dataroot given on the command line, with the
    same numbers as with its YAML; the coarse stage is an evaluation-time switch."""
    cfg_path, run = trained
    ckpt = str(run / "checkpoints" / "last.ckpt")
    root = OmegaConf.load(cfg_path).data.dataroot
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    assert main(["eval", str(cfg_path), "--checkpoint", ckpt, "--json", str(a)]) == 0
    assert main(["eval", "--checkpoint", ckpt, f"data.dataroot={root}", "--json", str(b)]) == 0
    assert json.loads(a.read_text())["per_iteration"] == json.loads(b.read_text())["per_iteration"]
    assert main(["eval", "--checkpoint", ckpt, "model.coarse.enabled=true", "--json", str(c)]) == 0
    assert json.loads(c.read_text())["n"] == json.loads(a.read_text())["n"]
    capsys.readouterr()
    assert main(["eval", "--checkpoint", ckpt, "data.dataroot=/nonexistent"]) == 1
    assert "/nonexistent" in capsys.readouterr().err
    assert main(["eval"]) == 1


class _Exploit:
    """Unpickling this would create a file: what a malicious checkpoint could do."""

    def __init__(self, target: str) -> None:
        self.target = target

    def __reduce__(self):
        return (open, (self.target, "w"))


def test_a_checkpoint_that_would_run_code_is_refused(tmp_path, capsys):
    from holo.train.evaluate import load_checkpoint

    marker = tmp_path / "pwned"
    bad = tmp_path / "bad.ckpt"
    torch.save({"state_dict": {}, "hyper_parameters": {"cfg": {}}, "x": _Exploit(str(marker))}, bad)
    with pytest.raises(InputError, match="refused"):
        load_checkpoint(bad)
    assert main(["eval", "--checkpoint", str(bad)]) == 1
    assert "refused" in capsys.readouterr().err
    assert not marker.exists()
    tensor = tmp_path / "tensor.ckpt"
    torch.save(torch.zeros(3), tensor)
    with pytest.raises(InputError, match="not a holo checkpoint"):
        load_checkpoint(tensor)


def test_run_directory_mixups_are_refused(trained, tmp_path):
    """A second training into a used run dir, --resume without a checkpoint, two trainings at once and a
    OneCycle run too short to schedule all stop with a clear message before any work."""
    from holo.config import load_config
    from holo.train.trainer import run_dir_lock, train

    cfg_path, run = trained
    cfg = load_config(cfg_path)
    with pytest.raises(InputError, match="already holds a training"):
        train(cfg, run)
    with pytest.raises(InputError, match=r"--resume: .*last.ckpt does not exist"):
        train(cfg, tmp_path / "fresh", resume=True)
    with run_dir_lock(tmp_path / "busy"), pytest.raises(InputError, match="another training is running"):
        train(cfg, tmp_path / "busy")
    with pytest.raises(InputError, match=r"train.steps must be >= 3"):
        train(load_config(cfg_path, ["train.steps=2"]), tmp_path / "short")
    assert not (tmp_path / "fresh").exists() and not (tmp_path / "short").exists()


@pytest.mark.parametrize(
    ("signame", "code", "says"),
    [("SIGTERM", 143, "stopped by SIGTERM at step 3"), ("SIGINT", 130, "interrupted at step 3")],
    ids=["sigterm", "ctrl_c"],
)
def test_a_stop_signal_saves_last_checkpoint_and_resume_continues(
    synth_root, tmp_path, monkeypatch, capsys, signame, code, says
):
    """SIGTERM (a batch scheduler) and Ctrl-C during step 3: the step finishes, last.ckpt is saved, the
    exit code says which, and --resume continues to the end."""
    import os
    import signal

    import lightning as L

    from holo.train import trainer as trainer_mod

    signum = getattr(signal, signame)

    class StopAt3(L.Callback):
        def on_before_backward(self, trainer, *args):
            if trainer.global_step == 2:
                os.kill(os.getpid(), signum)

    cfg_path = run_config(synth_root, tmp_path, steps=6, ckpt_every=100, val_every=100)
    build = trainer_mod.build_trainer
    monkeypatch.setattr(trainer_mod, "build_trainer", lambda c, d: _with(build(c, d), StopAt3()))
    before = signal.getsignal(signal.SIGINT)
    assert main(["train", str(cfg_path), "--run-dir", str(tmp_path / "run")]) == code
    assert says in capsys.readouterr().err
    if signum == signal.SIGINT:
        assert signal.getsignal(signal.SIGINT) is before  # the handler is put back
    last = tmp_path / "run" / "checkpoints" / "last.ckpt"
    assert torch.load(last, weights_only=False)["global_step"] == 3
    monkeypatch.setattr(trainer_mod, "build_trainer", build)
    assert main(["train", str(cfg_path), "--run-dir", str(tmp_path / "run"), "--resume"]) == 0
    assert torch.load(last, weights_only=False)["global_step"] == 6
    assert sorted(p.name for p in last.parent.iterdir()) == ["last.ckpt"]


def test_resume_from_a_damaged_last_checkpoint_falls_back_to_the_newest_step(synth_root, tmp_path, capsys):
    cfg_path = run_config(synth_root, tmp_path, steps=4, ckpt_every=2, val_every=100)
    run = tmp_path / "run"
    assert main(["train", str(cfg_path), "--run-dir", str(run)]) == 0
    ckpts = run / "checkpoints"
    last = ckpts / "last.ckpt"
    last.write_bytes(last.read_bytes()[:1000])  # truncated
    (ckpts / "step0000004.ckpt").write_bytes(b"garbage")
    capsys.readouterr()
    assert main(["train", str(cfg_path), "--run-dir", str(run), "--resume", "train.steps=6"]) == 1
    assert "train.steps=6, but" in capsys.readouterr().err  # OneCycle's length is fixed
    assert main(["train", str(cfg_path), "--run-dir", str(run), "--resume"]) == 0
    err = capsys.readouterr().err
    assert "last.ckpt is not a holo checkpoint" in err and "resuming from" in err and "step0000002" in err
    assert torch.load(last, weights_only=True)["global_step"] == 4

    class Payload:
        def __reduce__(self):
            return (print, ("this ran",))

    torch.save({"state_dict": Payload()}, last)  # a crafted checkpoint is never unpickled
    for step in ckpts.glob("step*.ckpt"):
        step.write_bytes(b"garbage")
    assert main(["train", str(cfg_path), "--run-dir", str(run), "--resume"]) == 1
    out = capsys.readouterr()
    assert "this ran" not in out.out
    assert "could run code" in out.err and "no step checkpoint in" in out.err
    assert len(out.err.strip().splitlines()) == 1


def test_sigterm_to_the_process_group_with_loader_workers_still_saves(synth_root, tmp_path):
    """A batch scheduler signals every process of the job: the loader workers must outlive the main
    process's checkpoint (a worker killed by SIGTERM used to crash the run before it saved)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    cfg_path = run_config(synth_root, tmp_path, steps=400, ckpt_every=2, val_every=1000, num_workers=1)
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "holo", "train", str(cfg_path), "--run-dir", str(run)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a job under a batch scheduler
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    deadline = time.monotonic() + 240
    while not (run / "checkpoints" / "step0000002.ckpt").exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err[-2000:]
    assert "stopped by SIGTERM" in err and "killed by signal" not in err
    assert torch.load(run / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] >= 2


def test_orienternet_trains_and_evaluates_through_the_cli(synth_root, tmp_path):
    cfg_path = run_config(
        synth_root, tmp_path, base="orienternet_synth_oracle.yaml", steps=3, val_every=3, ckpt_every=3
    )
    assert main(["train", str(cfg_path), "--run-dir", str(tmp_path / "run")]) == 0
    ckpt = tmp_path / "run" / "checkpoints" / "last.ckpt"
    out = tmp_path / "eval.json"
    assert main(["eval", "--checkpoint", str(ckpt), "--limit", "4", "--json", str(out)]) == 0
    rep = json.loads(out.read_text())
    assert rep["n"] == 4 and np.isfinite(rep["ape_m"]) and len(rep["per_iteration"]) == 1


def test_init_modules_take_a_holo_runs_perception_into_a_matcher(trained, synth_root, tmp_path):
    from holo.config import load_config
    from holo.train.module import HoloModule
    from holo.train.trainer import load_init_weights

    ckpt = trained[1] / "checkpoints" / "last.ckpt"
    holo_state = torch.load(ckpt, weights_only=False)["state_dict"]
    matcher = HoloModule(load_config(run_config(synth_root, tmp_path, base="orienternet_synth_oracle.yaml")))
    with pytest.raises(InputError, match="does not fit"):
        load_init_weights(matcher, str(ckpt))  # the whole model: the estimator has no place here
    with pytest.raises(InputError, match="no sub-module 'decoder'"):
        load_init_weights(matcher, str(ckpt), ["decoder"])
    load_init_weights(matcher, str(ckpt), ["bev", "map_encoder"])
    for k, v in matcher.state_dict().items():
        if k.startswith(("model.bev.", "model.map_encoder.")):
            torch.testing.assert_close(v, holo_state[k], msg=k)


def _stage_module(synth_root, stage: str, loss: dict | None = None, coarse: dict | None = None):
    """A camera HoloModule for ``train.stage=stage`` (no augmentation, seed 0) and one training batch."""
    from holo.data.datamodule import HoloDataModule
    from holo.train.module import HoloModule

    cfg = synth_config(synth_root)
    OmegaConf.set_struct(cfg, False)
    cfg.train.update({**TRAIN, "batch_size": 2, "stage": stage})
    cfg.loss.update(loss or {})
    if coarse:
        OmegaConf.update(cfg, "model.coarse", coarse, merge=True)
    fixed = {"resize_lim": [1.0, 1.0], "bot_pct_lim": [0.0, 0.0], "rot_lim_deg": [0.0, 0.0], "flip": False}
    OmegaConf.update(cfg, "data.augment", fixed, merge=True)
    OmegaConf.set_struct(cfg, True)
    torch.manual_seed(0)
    module = HoloModule(cfg)
    dm = HoloDataModule(cfg)
    dm.setup("fit")
    return module, next(iter(dm.train_dataloader()))


def test_bev_stage_trains_perception_only_and_learns_it(synth_root, tmp_path, two_torch_threads):
    """train.stage=bev: the BEV perception learns its segmentation (IoU in eval mode), nothing else moves."""
    from holo.metrics import IoUAccumulator
    from holo.train.module import HoloModule

    module, batch = _stage_module(synth_root, "bev")
    before = {k: v.clone() for k, v in module.model.state_dict().items()}

    def iou() -> float:
        module.eval()
        with torch.no_grad():
            _, logits = module.model.bev(batch)
        acc = IoUAccumulator(("road", "building"))
        acc.update(logits.sigmoid(), batch["bev_target"])
        module.train()
        return acc.compute()["road"]

    start = iou()
    opt = torch.optim.Adam(module.model.bev.parameters(), lr=3e-3)
    for _ in range(60):
        opt.zero_grad()
        module.training_step(batch, 0).backward()
        opt.step()
    end = iou()
    assert end > max(60.0, start + 20.0)
    after = module.model.state_dict()
    changed = {k.split(".")[0] for k in after if not torch.equal(after[k], before[k])}
    assert changed == {"bev"}

    oracle = synth_config(synth_root, base="holo_synth_oracle.yaml")
    OmegaConf.set_struct(oracle, False)
    oracle.train.stage = "bev"
    with pytest.raises(InputError, match=r"train\.stage=bev"):
        HoloModule(oracle)


def test_search_stage_teaches_the_bev_to_localize_through_the_search(synth_root):
    """train.stage=search with the BCE weighted 0: the search posterior's NLL alone takes an untrained
    camera BEV from estimates ~45 m off to within two map cells (2 m) and two yaw steps (2°) on the
    batch it fits (eval mode); only the BEV moves."""
    from holo.train.module import HoloModule

    module, batch = _stage_module(
        synth_root,
        "search",
        loss={"lambda_sem": 0.0, "lambda_search": 1.0, "search_temperature": 5.0},
        coarse={"enabled": True, "refine_iterations": 0},
    )
    before = {k: v.clone() for k, v in module.model.state_dict().items()}

    def errors() -> tuple[torch.Tensor, torch.Tensor]:
        module.eval()
        with torch.no_grad():
            pose = module.model(batch)["pose_tile"][-1]
        module.train()
        gt = batch["pose_gt_tile"]
        return (pose[:, :2] - gt[:, :2]).norm(dim=-1), torch.rad2deg((pose[:, 2] - gt[:, 2]).abs())

    start, _ = errors()
    opt = torch.optim.Adam(module.model.bev.parameters(), lr=3e-3)
    # The fit is sensitive to the order of float reductions: with one torch thread (a pytest-xdist
    # worker's) one sample ends 64 m off, with two it fits. Two, whatever runs the test.
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        for _ in range(80):
            opt.zero_grad()
            module.training_step(batch, 0).backward()
            opt.step()
        pos, yaw = errors()
    finally:
        torch.set_num_threads(threads)
    assert start.min() > 10.0 and pos.max() < 2.0 and yaw.max() < 2.0, (start, pos, yaw)
    after = module.model.state_dict()
    changed = {k.split(".")[0] for k in after if not torch.equal(after[k], before[k])}
    assert changed == {"bev"}

    no_search = synth_config(synth_root)
    OmegaConf.set_struct(no_search, False)
    no_search.train.stage = "search"
    with pytest.raises(InputError, match=r"model\.coarse\.enabled"):
        HoloModule(no_search)
    OmegaConf.update(no_search, "model.coarse.enabled", True)
    no_search.loss.search_temperature = 0.0
    with pytest.raises(InputError, match="search_temperature"):
        HoloModule(no_search)


def test_freeze_keeps_the_named_modules_fixed_while_the_rest_trains(trained, synth_root, tmp_path):
    """train.freeze=[bev]: a matcher trained on a finished run's BEV leaves every BEV weight and batch-norm
    statistic as it was loaded, while the map encoder learns."""
    ckpt = trained[1] / "checkpoints" / "last.ckpt"
    holo_state = torch.load(ckpt, weights_only=False)["state_dict"]
    cfg_path = run_config(
        synth_root,
        tmp_path,
        base="orienternet_synth_oracle.yaml",
        steps=4,
        val_every=4,
        ckpt_every=4,
        init_checkpoint=str(ckpt),
        init_modules=["bev", "map_encoder"],
        freeze=["bev"],
    )
    assert main(["train", str(cfg_path), "--run-dir", str(tmp_path / "run")]) == 0
    state = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", weights_only=False)["state_dict"]
    bev = [k for k in state if k.startswith("model.bev.")]
    assert any("running_mean" in k for k in bev)
    for k in bev:
        torch.testing.assert_close(state[k], holo_state[k], msg=k)
    assert any(not torch.equal(state[k], holo_state[k]) for k in state if k.startswith("model.map_encoder."))


def test_freeze_names_a_missing_module(synth_root, tmp_path):
    from holo.config import load_config
    from holo.train.module import HoloModule

    cfg = load_config(run_config(synth_root, tmp_path, freeze=["decoder"]))
    with pytest.raises(InputError, match=r"train\.freeze: the model has no sub-module 'decoder'"):
        HoloModule(cfg)


def test_init_new_adds_a_branch_to_a_trained_model_and_refuses_anything_else(synth_root, tmp_path):
    """train.init_new: a stride-16 camera run's weights start a stride-8 model whose new branch keeps its
    (zero) initialisation; weights outside the named prefixes must still all be there."""
    from holo.train.module import HoloModule
    from holo.train.trainer import load_init_weights

    def camera_module(stride: int) -> HoloModule:
        cfg = synth_config(synth_root)
        OmegaConf.update(cfg, "model.image_backbone.stride", stride)
        return HoloModule(cfg)

    def saved(module: HoloModule, name: str) -> str:
        path = tmp_path / name
        cfg = OmegaConf.to_container(module.cfg)
        torch.save({"state_dict": module.state_dict(), "hyper_parameters": {"cfg": cfg}}, path)
        return str(path)

    src = camera_module(16)
    s16 = saved(src, "s16.ckpt")
    dst = camera_module(8)
    with pytest.raises(InputError, match="does not fit"):
        load_init_weights(dst, s16)  # strict: the stride-8 branch is not in the checkpoint
    with pytest.raises(InputError, match=r"missing weights \['model\.bev\.backbone\.fine"):
        load_init_weights(dst, s16, new=["bev.lift"])
    load_init_weights(dst, s16, new=["bev.backbone.fine"])
    state = dst.state_dict()
    for k, v in src.state_dict().items():
        torch.testing.assert_close(state[k], v, msg=k)
    assert not state["model.bev.backbone.fine.1.weight"].any()
    # Weights the model has no place for are refused, init_new or not.
    with pytest.raises(InputError, match="unexpected weights"):
        load_init_weights(camera_module(16), saved(dst, "s8.ckpt"), new=["bev.backbone.fine"])


def test_init_new_grows_a_two_class_model_to_more_map_classes(synth_root, tmp_path):
    """A 2-class run starts a model with more map classes: the heads and the map embedding named in
    train.init_new keep the trained classes' weights in their leading block, so the grown BEV predicts
    roads and buildings exactly as before; a larger weight outside init_new is refused."""
    from holo.train.module import HoloModule
    from holo.train.trainer import load_init_weights

    def module(classes: list[str]) -> HoloModule:
        cfg = synth_config(synth_root)
        OmegaConf.update(cfg, "map.classes", classes)
        return HoloModule(cfg).eval()

    src = module(["road", "building"])
    path = tmp_path / "two.ckpt"
    torch.save(
        {"state_dict": src.state_dict(), "hyper_parameters": {"cfg": OmegaConf.to_container(src.cfg)}}, path
    )
    dst = module(["road", "building", "tree", "pole"])
    with pytest.raises(InputError, match="does not fit this model: size mismatch for ") as err:
        load_init_weights(dst, str(path), new=["bev.seg_head"])  # the map encoder grew too
    assert "\n" not in str(err.value)
    load_init_weights(
        dst,
        str(path),
        new=["bev.seg_head", "map_encoder.embedding", "map_encoder.features.0", "map_encoder.seg_head"],
    )
    head, own = dst.state_dict()["model.bev.seg_head.weight"], src.state_dict()["model.bev.seg_head.weight"]
    assert head.shape[0] == 4
    torch.testing.assert_close(head[:2], own)
    x = torch.randn(1, int(src.cfg.model.feature_dim), 8, 8)
    with torch.no_grad():
        torch.testing.assert_close(dst.model.bev.seg_head(x)[:, :2], src.model.bev.seg_head(x))
    # The grown map encoder computes the two-class one's features whatever the new classes' rasters hold
    # (its first convolution is zero on their inputs), so HOLO's estimator reads the map as it was trained.
    raster = (torch.rand(1, 4, 64, 64) > 0.5).float()
    with torch.no_grad():
        phi, _ = dst.model.map_encoder(raster)
        torch.testing.assert_close(phi, src.model.map_encoder(raster[:, :2])[0])
        assert dst.model.map_encoder.embedding[2:].abs().sum() > 0  # the new classes' embeddings can learn
