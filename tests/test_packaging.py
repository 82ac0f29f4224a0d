"""A plain install (no extras) holds what a user runs: the policy, the guard, the envs, recording and their CLIs.

The fresh venv gets the project's wheel (`pip install --no-deps`) and exactly the distributions a plain
`pip install lerobot_policy_safari` resolves to: the closure of the wheel's own requirements without extras,
evaluated with pip's marker rules and linked from this interpreter's site-packages (the same versions the
registry would give, without downloading 6 GB). The harness's extra and the dev tools are therefore absent
there, as after a real plain install (scipy excepted: metaworld requires it, so every install has it).
"""

import json
import os
import re
import shutil
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

import pytest
from packaging.markers import default_environment
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
DIST = "lerobot_policy_safari"
HARNESS_ONLY = ("submitit",)  # the experiments extra


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def requirement_closure(requirements: list[str]) -> set[str]:
    """The canonical names of every distribution these requirement strings pull in (extras followed)."""
    seen: dict[str, set[str]] = {}
    todo = [(Requirement(r), "") for r in requirements]
    while todo:
        req, extra = todo.pop()
        if req.marker is not None and not req.marker.evaluate({**default_environment(), "extra": extra}):
            continue
        name = canonical(req.name)
        wanted = set(req.extras) | {""}
        if name in seen and wanted <= seen[name]:
            continue
        seen.setdefault(name, set()).update(wanted)
        try:
            reqs = distribution(req.name).requires or []
        except PackageNotFoundError:
            continue  # an optional dependency not installed here: a plain install would not need it either
        for sub in reqs:
            for e in wanted:
                todo.append((Requirement(sub), e))
    return set(seen)


def project_requirements() -> list[str]:
    import tomllib

    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]


def link_distribution(name: str, site: Path) -> None:
    """Link a distribution's top-level entries (its packages, modules, .libs and dist-info) into `site`."""
    dist = distribution(name)
    here = Path(dist.locate_file(""))
    for entry in {Path(f).parts[0] for f in dist.files or [] if not str(f).startswith("..")}:
        source, target = here / entry, site / entry
        if source.exists() and not target.exists() and entry != "__pycache__":
            target.symlink_to(source)


def test_the_closure_of_a_plain_install_lacks_the_harness_extra():
    closure = requirement_closure(project_requirements())
    assert "lerobot" in closure and "torch" in closure and "mujoco" in closure
    assert not closure & set(HARNESS_ONLY) and "scipy" in closure


@pytest.fixture(scope="module")
def fresh_venv(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("plain")
    source, wheels = tmp / "source", tmp / "wheels"  # a copy: building writes build/ next to the sources
    shutil.copytree(
        ROOT, source, ignore=shutil.ignore_patterns(".venv", ".git", "build", "docs", "outputs", "*.egg-info")
    )
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(source)],
        check=True, capture_output=True,
    )  # fmt: skip
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = Path(
        subprocess.run(
            [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True, capture_output=True, text=True,
        ).stdout.strip()
    )  # fmt: skip
    wheel = next(wheels.glob(f"{DIST}-*.whl"))
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q", str(wheel)],
        check=True, capture_output=True,
    )  # fmt: skip
    for name in sorted(requirement_closure(project_requirements())):
        link_distribution(name, site)
    return venv


def run_plain(venv: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(MUJOCO_GL="egl", HF_HUB_OFFLINE="1", PATH=f"{venv / 'bin'}:{env.get('PATH', '')}")
    proc = subprocess.run(list(args), cwd=cwd, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, (
        f"{args[:3]} failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    )
    return proc


def test_a_plain_install_imports_and_runs_the_users_commands(fresh_venv, tmp_path):
    python = str(fresh_venv / "bin" / "python")
    probe = run_plain(
        fresh_venv, python, "-c",
        "import importlib.util, json, sys, lerobot_safari; from lerobot_safari import SafariPolicy, SafariGuardPolicy; "
        "print(json.dumps({'extra': [n for n in ('submitit',) if importlib.util.find_spec(n)], "
        "'file': lerobot_safari.__file__, 'harness': [m for m in sys.modules if 'experiments' in m]}))",
        cwd=tmp_path,
    )  # fmt: skip
    found = json.loads(probe.stdout.strip().splitlines()[-1])
    # the wheel's copy (not this checkout), without the harness's extra, and importing it loads no harness
    assert found["extra"] == [] and str(ROOT) not in found["file"] and found["harness"] == [], found
    data, train = tmp_path / "demos", tmp_path / "train"
    run_plain(
        fresh_venv, "safari-record", "--env.type=safari_fetch_pick_place", "--dataset.repo_id=local/plain",
        f"--dataset.root={data}", "--dataset.num_episodes=4", "--seed=100", cwd=tmp_path,
    )  # fmt: skip
    run_plain(
        fresh_venv, python, "-m", "lerobot.scripts.lerobot_train", "--policy.type=safari",
        "--dataset.repo_id=local/plain", f"--dataset.root={data}", "--dataset.eval_split=0.5",
        f"--output_dir={train}", "--steps=20", "--batch_size=16", "--save_freq=20", "--num_workers=0",
        "--policy.device=cpu", "--policy.push_to_hub=false", cwd=tmp_path,
    )  # fmt: skip
    model = train / "checkpoints" / "last" / "pretrained_model"
    run_plain(fresh_venv, "safari-calibrate", f"--policy_path={model}", cwd=tmp_path)
    guard = tmp_path / "guard"
    run_plain(
        fresh_venv, "safari-guard", f"--actor.path={model}", f"--judge.path={model}", f"--output_dir={guard}",
        cwd=tmp_path,
    )  # fmt: skip
    run_plain(
        fresh_venv, python, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={guard}",
        "--env.type=safari_fetch_pick_place", "--eval.n_episodes=2", "--eval.batch_size=2",
        f"--output_dir={tmp_path / 'eval'}", "--policy.device=cpu", cwd=tmp_path,
    )  # fmt: skip
    assert (tmp_path / "eval" / "eval_info.json").is_file()
    harness = subprocess.run(
        [str(fresh_venv / "bin" / "safari-experiment"), "--help"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert harness.returncode == 1 and '".[experiments]"' in harness.stderr  # the harness says what it needs
