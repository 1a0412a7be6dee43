"""A wheel built from the checkout installs into a fresh venv, and there, with no checkout on the path, the shipped
models load and grasp one bin; weights that left the wheel say where they went."""

from __future__ import annotations

import os
import site
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
USE = textwrap.dedent("""
    import sys
    import gymnasium as gym
    import g2v_envs, g2v_sb3
    from g2v_sb3 import Grasp2Vec, InstanceGraspPolicy, LocalisingGrasper
    from g2v_sb3.qtopt import QTOpt
    from g2v_sb3.weights import ArchivedWeightsError

    assert "site-packages" in g2v_sb3.__file__, g2v_sb3.__file__
    model = Grasp2Vec.pretrained()
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True, n_objects=3)
    obs, info = env.reset(seed=0)
    trial = LocalisingGrasper(model).run(env, obs, info)
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(InstanceGraspPolicy.pretrained().grasp(env, obs, info))
    closed_loop, scene = QTOpt.pretrained("bin-continuous"), QTOpt.pretrained_env("bin-continuous")
    obs, _ = scene.reset(seed=0)
    assert scene.action_space.contains(closed_loop.predict(obs, deterministic=True)[0])
    try:
        Grasp2Vec.pretrained(name="diverse_64")
    except ArchivedWeightsError as e:
        print("archived:", e)
    print("ok", model.pretrained_name, trial.n_attempts, terminated, g2v_envs.__version__)
""")


def test_the_wheel_installs_and_its_models_run_without_the_checkout(tmp_path: Path) -> None:
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation",
                            "-q", "-w", str(tmp_path / "dist")], capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = next((tmp_path / "dist").glob("grasp2vec_gym-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    shipped = sorted(n.rsplit("/", 1)[1] for n in names if n.endswith(".pt"))
    assert shipped == ["grasp_critic_64.pt", "grasp_critic_fast_64.pt", "mixloc32k_64.pt", "paper44_64.pt",
                       "paper44_96.pt", "row8_fast.pt"]
    assert sorted(n.rsplit("/", 1)[1] for n in names if n.endswith(".zip")) == ["qtopt_bin_continuous.zip"]
    assert not any(n.startswith(("benchmarks/", "archive/", "tests/")) for n in names)
    assert sum(zipfile.ZipFile(wheel).getinfo(n).file_size for n in names) < 9 * 2**20

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    install = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
                             capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stderr[-2000:]
    # The dependencies (torch, gymnasium, pybullet...) come from this interpreter's site-packages, appended after
    # the fresh venv's own: a path line in a .pth file adds the folder, not the editable install's finder in it.
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    Path(purelib, "deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([str(py), "-c", USE], cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "ok mixloc32k_64" in out.stdout and out.stdout.strip().endswith("True 1.5.0"), out.stdout
    assert "archived: weights 'diverse_64'" in out.stdout and "archive/weights/diverse_64.pt" in out.stdout
