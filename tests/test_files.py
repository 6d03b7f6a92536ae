"""Atomic writes: complete files or nothing, with the permissions of a normally created file."""

import os
import stat

import matplotlib.pyplot as plt
import pytest

from holo.files import atomic_path, atomic_write
from holo.train.evaluate import write_json
from holo.viz.common import save_figure


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield 0o644
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_written_files_get_the_umask_permissions_not_0600(tmp_path, umask_022):
    atomic_write(tmp_path / "a.bin", lambda f: f.write(b"x"))
    write_json({"n": 1}, tmp_path / "r.json")
    save_figure(plt.figure(), tmp_path / "f.png")
    for name in ("a.bin", "r.json", "f.png"):
        assert _mode(tmp_path / name) == umask_022, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "f.png", "r.json"]


def test_a_failed_write_leaves_neither_file_nor_temporary(tmp_path):
    (tmp_path / "keep.json").write_text("old")
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "keep.json") as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert (tmp_path / "keep.json").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.json"]


def test_a_file_where_a_folder_should_be_and_a_full_disk_are_named_by_the_destination(tmp_path):
    import errno

    from holo.errors import InputError

    (tmp_path / "FILE").write_text("x")
    with pytest.raises(InputError, match=r"cannot write .*FILE/m\.onnx: .*FILE is not a directory"):
        with atomic_path(tmp_path / "FILE" / "m.onnx"):
            pass
    with pytest.raises(OSError) as info:
        with atomic_path(tmp_path / "out.ckpt") as tmp:
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp))
    assert info.value.filename == str(tmp_path / "out.ckpt") and info.value.errno == errno.ENOSPC
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FILE"]  # and no temporary left


def test_sigterm_during_a_write_removes_the_temporary(tmp_path):
    """A command stopped by SIGTERM (a batch scheduler) unwinds: its temporary file is not left behind."""
    import signal
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent(
        f"""
        import os, signal, sys
        from holo.cli import main as cli
        from holo.files import atomic_path

        def stuck(args):
            with atomic_path({str(tmp_path / "m.onnx")!r}):
                os.kill(os.getpid(), signal.SIGTERM)
                signal.pause()
        ns = cli.build_parser().parse_args(["export", "--checkpoint", "x"])
        sys.argv = ["holo", "export", "--checkpoint", "x"]
        cli.build_parser = lambda: type("P", (), {{"parse_known_args": lambda self, a: (ns, [])}})()
        ns.func = stuck
        sys.exit(cli.main())
        """
    )
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert run.returncode == 128 + signal.SIGTERM, run.stderr
    assert "holo export: stopped by SIGTERM" in run.stderr
    assert list(tmp_path.iterdir()) == []
