import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUP = ROOT / "scripts" / "setup_venv.sh"


def readme_commands() -> list[str]:
    readme = (ROOT / "README.md").read_text()
    return [line for line in readme.splitlines() if line.startswith("scripts/setup_venv.sh &&")]


def test_ci_runs_the_readme_test_command():
    commands = readme_commands()
    assert len(commands) == 2, "the README has exactly two fresh-machine commands"
    test_command = next(c for c in commands if "pytest" in c)
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_command in ci


def which(path: str, **extra: str) -> subprocess.CompletedProcess:
    env = {"PATH": path, "HOME": os.environ.get("HOME", "/"), **extra}
    return subprocess.run(["bash", str(SETUP), "--which"], env=env, capture_output=True, text=True)


def test_setup_finds_python312_on_a_plain_path(tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "python3.12").symlink_to(sys.executable)  # the interpreter running the tests is 3.12
    proc = which(f"{bin_dir}:/usr/bin:/bin")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(bin_dir / "python3.12")


def test_setup_finds_python312_on_this_machine_without_exports():
    # The user's own environment minus any version selection: it must still find a 3.12.
    env = {k: v for k, v in os.environ.items() if k not in ("PYENV_VERSION", "VIRTUAL_ENV")}
    env["PATH"] = os.pathsep.join(p for p in env["PATH"].split(os.pathsep) if ".venv" not in p)
    proc = subprocess.run(["bash", str(SETUP), "--which"], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    version = subprocess.run(
        [proc.stdout.strip(), "-c", "import sys; print(sys.version_info[:2])"], capture_output=True, text=True
    )
    assert version.stdout.strip() == "(3, 12)"


def test_setup_says_what_to_install_without_python312(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    for tool in ("bash", "grep", "sort", "tail", "dirname", "cat", "rm"):
        target = next(Path(d, tool) for d in ("/usr/bin", "/bin") if Path(d, tool).exists())
        (empty / tool).symlink_to(target)
    proc = which(str(empty))
    assert proc.returncode == 1
    assert "Python 3.12 not found" in proc.stderr and "pyenv install 3.12" in proc.stderr


def test_setup_rejects_a_wrong_safari_python(tmp_path):
    proc = which("/usr/bin:/bin", SAFARI_PYTHON=str(tmp_path / "nope"))
    assert proc.returncode == 1
    assert "SAFARI_PYTHON" in proc.stderr
