"""Bad inputs a user can give the CLI and the one-line answer each gets (docs/reliability.md lists the
same cases: the last test keeps that table current)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch

from holo.assets import helsinki_osm
from holo.cli.main import main

DOC = Path(__file__).resolve().parents[2] / "docs" / "reliability.md"
RASTER = ["osm", "rasterize", "{osm}", "--origin", "60.1699,24.9384", "--out", "{tmp}/t.png"]

#: (what the docs table calls it, argv, exit code, message the error line must hold)
CASES = [
    ("`--mpp 0`", [*RASTER, "--center", "0,0", "--mpp", "0"], 1, "positive number of metres per pixel"),
    ("`--yaw nan`", [*RASTER, "--center", "0,0", "--yaw", "nan"], 1, "--yaw must be a finite"),
    ("a tile of 100 km", [*RASTER, "--center", "0,0", "--size-m", "100000"], 1, "over 16384 px a side"),
    ("`--center -30,40`", [*RASTER, "--center", "-30,40"], 0, ""),
    (
        "an output inside a file",
        [*RASTER[:-1], "{tmp}/afile/t.png", "--center", "0,0"],
        1,
        "afile is not a directory",
    ),
    (
        "`--image-size 10x10`",
        ["synth", "--procedural", "--out", "{tmp}/ds", "--image-size", "10x10"],
        1,
        "outside 64x36",
    ),
    (
        "a negative seed",
        ["synth", "--procedural", "--out", "{tmp}/ds", "--seed", "-1"],
        1,
        "seed must be >= 0",
    ),
    (
        "`--limit 0`",
        ["eval", "configs/template_oracle.yaml", "--limit", "0"],
        2,
        "argument --limit: expected an integer >= 1, got '0'",
    ),
    ("a missing checkpoint", ["eval", "--checkpoint", "{tmp}/none.ckpt"], 1, "none.ckpt does not exist"),
    ("a tensor saved as .ckpt", ["eval", "--checkpoint", "{tmp}/tensor.ckpt"], 1, "not a holo checkpoint"),
    (
        "`--device cuda` without a GPU",
        ["bench", "configs/holo_synth_oracle.yaml", "--device", "cuda"],
        1,
        "no CUDA device",
    ),
    (
        "no `data.dataroot`",
        ["train", "configs/holo_nuscenes.yaml", "--run-dir", "{tmp}/run"],
        1,
        "data.dataroot is not set",
    ),
    (
        "`train.steps=2`",
        ["train", "configs/holo_synth_oracle.yaml", "--run-dir", "{tmp}/run", "train.steps=2"],
        1,
        "train.steps must be >= 3",
    ),
    (
        "`train.lr=nan`",
        ["train", "configs/holo_synth_oracle.yaml", "--run-dir", "{tmp}/run", "train.lr=nan"],
        1,
        "train.lr must be a finite number > 0, got nan",
    ),
    (
        "`train.batch_size=0`",
        ["train", "configs/holo_synth_oracle.yaml", "--run-dir", "{tmp}/run", "train.batch_size=0"],
        1,
        "train.batch_size must be a finite number >= 1, got 0",
    ),
    (
        "`train.threads=-2`",
        ["train", "configs/holo_synth_oracle.yaml", "--run-dir", "{tmp}/run", "train.threads=-2"],
        1,
        "train.threads must be a finite number >= 1, got -2",
    ),
    (
        "a misspelt key",
        ["train", "configs/holo_synth_oracle.yaml", "train.stpes=5"],
        1,
        "did you mean 'train.steps'",
    ),
    (
        "`data.noise_m=-1`",
        [
            "data",
            "show",
            "configs/template_oracle.yaml",
            "data.dataroot={root}",
            "data.noise_m=-1",
            "--out",
            "{tmp}/s.png",
        ],
        1,
        "data.noise_m must be a finite number >= 0",
    ),
    (
        "`data.noise_deg=nan` in eval",
        [
            "eval",
            "configs/template_oracle.yaml",
            "data.dataroot={root}",
            "data.noise_deg=nan",
            "--limit",
            "1",
        ],
        1,
        "data.noise_deg in [0, 180], got 30.0, nan",
    ),
    (
        "`data.noise_m=inf` in eval",
        ["eval", "configs/template_oracle.yaml", "data.dataroot={root}", "data.noise_m=inf", "--limit", "1"],
        1,
        "got inf, 30.0",
    ),
]


@pytest.mark.parametrize(("name", "argv", "code", "message"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_gets_one_line(name, argv, code, message, tmp_path, capsys, monkeypatch, synth_root):
    (tmp_path / "afile").write_text("x")
    torch.save(torch.zeros(3), tmp_path / "tensor.ckpt")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    args = [a.format(osm=helsinki_osm(), tmp=tmp_path, root=synth_root) for a in argv]
    try:
        rc = main(args)
    except SystemExit as exc:  # argparse refused an option's value
        rc = exc.code
    assert rc == code
    err = capsys.readouterr().err
    if code:
        assert message in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err


def test_the_docs_table_lists_every_case():
    rows = {m.group(1).strip() for m in re.finditer(r"^\| (.+?) \|", DOC.read_text(), re.M)}
    assert {c[0] for c in CASES} <= rows, {c[0] for c in CASES} - rows
