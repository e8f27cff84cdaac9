"""tools/with_tree.py: a script run with `manip` imported from another checkout."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_with_tree_imports_manip_from_the_given_checkout(tmp_path):
    for sub in ("manip", "kernels", "scenes"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "__init__.py").write_text(f"WHERE = {sub!r} + ' of the other tree'\n")
    (tmp_path / "kernels" / "extra.py").write_text("VALUE = 7\n")
    script = tmp_path / "show.py"
    script.write_text(
        "import sys, manip, manip.kernels, manip.kernels.extra\n"
        "print(manip.WHERE, '|', manip.kernels.WHERE, '|', manip.kernels.extra.VALUE, '|', sys.argv[1:])\n"
    )
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "with_tree.py"), str(tmp_path), str(script), "--flag", "3"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out.strip() == "manip of the other tree | kernels of the other tree | 7 | ['--flag', '3']"


def test_with_tree_refuses_a_folder_that_is_not_a_checkout(tmp_path):
    run = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "with_tree.py"), str(tmp_path), "x.py"],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2 and "not a checkout" in run.stderr and "Traceback" not in run.stderr
