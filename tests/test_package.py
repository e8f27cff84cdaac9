"""A plain, non-editable install carries the kernels and the packaged scenes."""

import subprocess
import sys
import zipfile

import pytest


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    root = __file__.rsplit("/tests/", 1)[0]
    cmd = [
        sys.executable,
        "-m",
        "pip",
        "wheel",
        root,
        "--no-deps",
        "--no-build-isolation",
        "-q",
        "-w",
        str(out),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(f"wheel build failed: {proc.stderr[-2000:]}")
    (path,) = out.glob("manip-*.whl")
    return path


def test_wheel_holds_kernels_and_scenes(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in ("example1", "example2", "example3", "hairpin"):
        assert f"manip/scenes/{name}.toml" in names
    assert "manip/kernels/field.py" in names and "manip/cli.py" in names


def test_installed_wheel_finds_packaged_scenes(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        check=True,
    )
    code = (
        "import manip.scene.files as s; print(s.packaged_names()); print(s.packaged_scene_path('example2'))"
    )
    proc = subprocess.run(
        [sys.executable, "-I", "-c", f"import sys; sys.path.insert(0, {str(target)!r}); {code}"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert "example2" in proc.stdout and str(target) in proc.stdout
