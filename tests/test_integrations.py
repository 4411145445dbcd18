"""The light core (no torch needed) and the SB3 bridge (gs_marl.integrations.sb3)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gs_marl import kernel
from gs_marl.envs.red import GreedyShooterRedVectorEnv
from gs_marl.envs.vector import GreedyShooterVectorEnv
from gs_marl.integrations import require

ROOT = Path(__file__).resolve().parents[1]


def run_without(modules: list[str], code: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter in which importing any of ``modules`` fails."""
    blocked = "import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in modules)
    return subprocess.run(
        [sys.executable, "-c", blocked + textwrap.dedent(code)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_core_envs_kernel_and_board_import_and_play_without_torch():
    result = run_without(
        ["torch", "stable_baselines3", "ray", "torchrl"],
        """
        import gymnasium as gym
        import gs_marl, gs_marl.board, gs_marl.cli, gs_marl.scoring.evaluate
        import gs_marl.submissions.writing, gs_marl.training, gs_marl.integrations, gs_marl.envs.red
        from gs_marl import rollout, suites
        env = gym.make_vec("gs_marl/GreedyShooter-v0", num_envs=4, vectorization_mode="vector_entry_point")
        import numpy as np
        env.reset(seed=0)
        env.step(np.zeros(4, np.int64))
        policy = gs_marl.load_policy("baselines/pure_pursuit")
        out = rollout.play(suites.canonical(), policy, gs_marl.make_config("reference"))
        print("played", len(out.outcome))
        print(sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "stable_baselines3", "ray", "torchrl") and sys.modules[m] is not None))
        """,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == ["played 80", "[]"]


@pytest.mark.parametrize("baseline", ["dqn", "ppo", "dqn_family", "dqn_paper"])
def test_a_learned_baseline_without_torch_names_the_extra(baseline):
    result = run_without(
        ["torch"],
        f"""
        import gs_marl
        try:
            gs_marl.load_policy("baselines/{baseline}")
        except Exception as exc:
            print(exc)
        """,
    )
    assert result.returncode == 0, result.stderr
    assert 'torch is not installed (a learned baseline): pip install "gs-marl[torch]"' in result.stdout


def test_require_names_the_extra_of_a_missing_module(monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(ImportError, match=r'pip install "gs-marl\[sb3\]"'):
        require("stable_baselines3", "the SB3 example")
    assert require("numpy") is np


# ---------------------------------------------------------------------------- SB3
def sb3_module():
    pytest.importorskip(
        "stable_baselines3", reason="the sb3 extra is not installed (pip install -e '.[sb3]')"
    )
    from gs_marl.integrations import sb3

    return sb3


def native_twin(adapter, side: str):
    """The native vector env started from the adapter's current starts."""
    n = adapter.num_envs
    native = (GreedyShooterVectorEnv if side == "blue" else GreedyShooterRedVectorEnv)(num_envs=n)
    state = adapter.world_state()
    obs, _ = native.reset(options={"blue": state[:, :3], "red": state[:, 3:]})
    return native, obs


@pytest.mark.parametrize("side", ["blue", "red"])
def test_sb3_vec_env_plays_the_native_vector_envs_games(side):
    sb3 = sb3_module()
    n = 64
    adapter = sb3.GreedyShooterSB3VecEnv(num_envs=n, side=side, seed=3)
    obs = adapter.reset()
    native, native_obs = native_twin(adapter, side)
    np.testing.assert_array_equal(obs, native_obs)
    rng = np.random.default_rng(0)
    live = np.ones(n, bool)  # games still in their first episode in both
    ended_seen = 0
    for _ in range(120):
        if side == "blue":
            actions = rng.integers(0, 10, n)
        else:
            actions = rng.uniform(-0.26, 0.26, (n, 1))
        obs, rewards, dones, infos = adapter.step(actions)
        n_obs, n_rewards, n_term, n_trunc, n_info = native.step(actions)
        for i in np.flatnonzero(live):
            seen = infos[i]["terminal_observation"] if dones[i] else obs[i]
            np.testing.assert_array_equal(seen, n_obs[i])
            assert rewards[i] == n_rewards[i] and dones[i] == (n_term[i] or n_trunc[i])
            assert infos[i]["outcome"] == n_info["outcome"][i]
            if dones[i]:
                assert infos[i]["TimeLimit.truncated"] == bool(n_trunc[i])
                ended_seen += 1
        live &= ~dones
    assert ended_seen == n and not live.any()
    # every game that ended started afresh at once from the training distribution
    assert (adapter.t < 120).all()


def test_sb3_restarts_are_training_starts_and_seeded():
    sb3 = sb3_module()
    a = sb3.GreedyShooterSB3VecEnv(num_envs=16, seed=7)
    b = sb3.GreedyShooterSB3VecEnv(num_envs=16, seed=7)
    np.testing.assert_array_equal(a.reset(), b.reset())
    for _ in range(150):
        actions = np.full(16, 3)
        oa, ra, da, _ = a.step(actions)
        ob, rb, db, _ = b.step(actions)
        np.testing.assert_array_equal(oa, ob)
    bf, rf = kernel.can_fire(a.world_state(), a.config)
    assert not (bf | rf).any()


def test_sb3_learns_and_the_model_is_a_submission(tmp_path):
    sb3 = sb3_module()
    from stable_baselines3 import DQN, PPO

    from gs_marl import board, cli
    from gs_marl.submissions.writing import check_submission

    env = sb3.GreedyShooterSB3VecEnv(num_envs=8, seed=0)
    ppo = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu").learn(512)
    directory = sb3.write_sb3_submission(tmp_path / "ppo", ppo, name="sb3-ppo-test")
    assert (directory / "weights.zip").is_file()
    argv = ["submit", str(directory), "--board-dir", str(tmp_path / "board"), "--tracks", "canonical"]
    assert cli.main([*argv, "--no-figures", "--quiet"]) == 0
    assert set(board.read_results(tmp_path / "board")["submission"]) == {"sb3-ppo-test"}

    red_env = sb3.GreedyShooterSB3VecEnv(num_envs=8, side="red", seed=0, red_actions="discrete")
    dqn = DQN("MlpPolicy", red_env, learning_starts=64, seed=0, device="cpu").learn(256)
    red_dir = sb3.write_sb3_submission(
        tmp_path / "red", dqn, name="sb3-dqn-red", side="red", variant="red-discrete"
    )
    out = check_submission(red_dir)
    assert out.outcome.shape == (80,)
    policy = sb3.load_sb3_policy(red_dir / "weights.zip", "DQN", side="red")
    assert policy.act(np.zeros((5, 3)) + 0.5).dtype == np.int64


def docs_block(page: str, needle: str) -> str:
    """The ```python block of ``docs/PAGE`` that contains ``needle``."""
    text = (ROOT / "docs" / page).read_text()
    blocks = [b.split("```", 1)[0] for b in text.split("```python\n")[1:]]
    (block,) = [b for b in blocks if needle in b]
    return block


def test_the_docs_sb3_red_recipe_writes_a_red_that_loads_and_is_scored(tmp_path, monkeypatch):
    """docs/integrations.md's SB3 recipe, run as written (a smaller training budget): the
    red it writes says side = "red", loads, and is scored against a board's blue field."""
    sb3_module()
    import tomllib
    import torch

    from gs_marl import board, cli

    block = docs_block("integrations.md", "write_sb3_submission(")
    assert block.count("learn(100_000)") == 1
    torch.set_num_threads(1)
    monkeypatch.chdir(tmp_path)
    exec(compile(block.replace("learn(100_000)", "learn(4_096)"), "docs/integrations.md", "exec"), {})
    directory = tmp_path / "runs" / "my_red_ppo"
    assert tomllib.loads((directory / "submission.toml").read_text())["side"] == "red"
    assert [p.name for p in (tmp_path / "runs").iterdir()] == ["my_red_ppo"]  # no leftovers
    argv = ["--board-dir", str(tmp_path / "board"), "--no-figures", "--quiet"]
    shutil.copytree(ROOT / "baselines" / "pure_pursuit", tmp_path / "pure_pursuit")  # beside the board
    assert cli.main(["submit", str(tmp_path / "pure_pursuit"), "--tracks", "canonical", *argv]) == 0
    assert cli.main(["submit", str(directory), *argv]) == 0
    rows = board.read_results(tmp_path / "board")
    red = rows[rows["submission"] == "my-red-ppo"]
    assert set(red["side"]) == {"red"} and set(red["blue"]) == {"pure_pursuit"} and len(red) == 80


def test_sb3_side_comes_from_the_model_and_a_contradiction_is_refused(tmp_path):
    sb3 = sb3_module()
    from stable_baselines3 import PPO

    red_env = sb3.GreedyShooterSB3VecEnv(num_envs=8, side="red", seed=0)
    model = PPO("MlpPolicy", red_env, n_steps=8, batch_size=64, n_epochs=1, seed=0, device="cpu")
    assert sb3.side_of(model) == "red"
    with pytest.raises(ValueError, match="side='blue' contradicts the model: it was trained on"):
        sb3.write_sb3_submission(tmp_path / "red", model, name="x", side="blue")
    assert not (tmp_path / "red").exists()
    blue = PPO("MlpPolicy", sb3.GreedyShooterSB3VecEnv(num_envs=8, seed=0), n_steps=8, seed=0, device="cpu")
    assert sb3.side_of(blue) == "blue"
    model.env = None  # a loaded model has no env: its Box action space says red
    assert sb3.side_of(model) == "red"
    with pytest.raises(ValueError, match=r"its action space is Box"):
        sb3.side_of(model, "blue")


def test_train_without_torch_names_the_extra():
    result = run_without(
        ["torch"],
        """
        from gs_marl import cli
        print(cli.main(["train", "dqn", "--steps", "10"]))
        """,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "2"
    assert 'gs-marl train dqn: torch is not installed: pip install "gs-marl[torch]"' in result.stderr


@pytest.mark.parametrize("side", ["blue", "red"])
def test_sb3_vec_env_under_observation_noise_plays_the_true_states(side):
    sb3 = sb3_module()
    import gs_marl

    noisy = gs_marl.get_variant("noisy").config()
    env = sb3.GreedyShooterSB3VecEnv(num_envs=32, preset=noisy, side=side, seed=1)
    obs = env.reset()
    true_blue, true_red = kernel.observe(env.world_state())
    true = true_blue if side == "blue" else true_red
    assert 0 < np.abs(obs[:, :2] - true[:, :2]).max() < 0.2  # positions noisy, by about the noise
    actions = np.full(32, 2) if side == "blue" else np.zeros((32, 1))
    for _ in range(101):
        obs, rewards, dones, infos = env.step(actions)
    assert all("outcome" in info for info in infos)
    bf, rf = kernel.can_fire(env.world_state(), env.config)
    assert not ((bf | rf) & (env.t == 0)).any()  # restarts are fair starts of the true state
