"""The task environments: Gymnasium's conformance, seeds, vector envs, baselines, bad input."""

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

import springmesh.envs
from springmesh.cli import main
from springmesh.envs import ENV_IDS, make_env, resolve_id
from springmesh.envs.policies import make_policy
from springmesh.errors import ParameterError, UnsupportedSceneError

SMALL = {"cells": (6, 6), "size": (0.3, 0.3)}  # a quick cloth for most tests
PAD = {"cells": (4, 4), "size": (0.04, 0.04)}


def small(env_id: str, **kwargs):
    base = PAD if "PadPress" in env_id else SMALL
    return make_env(env_id, **{**base, **kwargs})


# Node positions and velocities have no bounds: the Box is infinite on purpose, as MuJoCo's.
@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum):UserWarning")
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_env_passes_gymnasiums_check(env_id):
    base = PAD if "PadPress" in env_id else SMALL
    check_env(gym.make(env_id, render_mode="rgb_array", width=32, height=32, **base).unwrapped)


def test_importing_registers_and_the_module_prefix_finds_them():
    assert set(ENV_IDS) <= set(gym.registry)
    env = gym.make("springmesh.envs:springmesh/ClothCornerLift-v0", **SMALL)
    assert isinstance(env.unwrapped, springmesh.envs.SpringmeshEnv)
    assert resolve_id("ClothFold") == resolve_id("springmesh/ClothFold-v0")


def _rollout(env, seed: int, steps: int) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out.append(obs)
    return out


@pytest.mark.parametrize("env_id", ["springmesh/ClothCornerLift-v0", "springmesh/ClothFlatten-v0"])
def test_a_seed_and_the_same_actions_give_bit_identical_observations(env_id):
    a = _rollout(small(env_id), 7, 8)
    b = _rollout(small(env_id), 7, 8)
    c = _rollout(small(env_id), 8, 8)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b, strict=True))
    assert a[0].tobytes() != c[0].tobytes()  # the seed draws the start


def test_a_calibrated_preset_names_the_material():
    env = small("springmesh/ClothCornerLift-v0", material="cotton")
    env.reset(seed=0)
    m = env.scene.material
    assert m.k != 50.0 and m.node_gravity and m.fixed == "none"  # cotton's, on the ground
    obs, *_ = env.step(np.zeros(5))
    assert np.isfinite(obs).all()


def test_randomised_material_is_drawn_per_reset_within_its_range():
    env = small("springmesh/ClothCornerLift-v0", randomize={"k": (30.0, 80.0)})
    ks = []
    for seed in range(4):
        env.reset(seed=seed)
        ks.append(env.scene.material.k)
    assert all(30 <= k <= 80 for k in ks) and len(set(ks)) == 4


@pytest.mark.parametrize("obs_mode, shape, dtype", [
    ("points", (49, 3), np.float32), ("rgb", (24, 40, 3), np.uint8),
])  # fmt: skip
def test_observation_modes_have_their_shapes(obs_mode, shape, dtype):
    env = small("springmesh/ClothCornerLift-v0", obs_mode=obs_mode, width=40, height=24,
                render_mode="rgb_array")  # fmt: skip
    obs, _ = env.reset(seed=0)
    assert obs.shape == shape == env.observation_space.shape and obs.dtype == dtype
    frame = env.render()
    assert frame.shape == (24, 40, 3) and frame.dtype == np.uint8 and frame.std() > 0


def test_the_scripted_corner_lift_succeeds_on_a_small_cloth():
    env = small("springmesh/ClothCornerLift-v0")
    for seed in range(3):
        env.reset(seed=seed)
        policy = make_policy("scripted", env)
        for _ in range(env.horizon):
            _, _, term, trunc, info = env.step(policy(env))
            if term or trunc:
                break
        assert term and info["is_success"], (seed, info)
        assert info["held"] and info["slip"] < 0.002 and info["grip_force"] > 0


def test_a_hand_with_a_grip_force_squeezes_with_it_and_lifts():
    # The hand closes as the gripper's force setting does (20 N here), not to a width.
    env = small("springmesh/ClothCornerLift-v0", grip_force=20.0)
    env.reset(seed=0)
    policy = make_policy("scripted", env)
    hand = env.tool
    held = []
    for _ in range(env.horizon):
        _, _, term, trunc, info = env.step(policy(env))
        if hand.closing and hand.settled:
            held.append(hand.squeeze)
        if term or trunc:
            break
    assert term and info["is_success"], info
    assert held and all(abs(f - 20.0) <= 2.0 for f in held[-5:])
    # where it held, the fingers stopped short of the closed grip
    assert hand.gripper.opening > hand.grip
    with pytest.raises(ParameterError, match="grip_force"):
        make_env("springmesh/ClothCornerLift-v0", grip_force=-1.0)
    with pytest.raises(ParameterError, match="force"):
        make_env("springmesh/ClothCornerLift-v0", grip_force=500.0)  # past the 2F-85's 235 N


def test_the_scripted_press_holds_its_force():
    env = small("springmesh/PadPress-v0")
    env.reset(seed=0)
    policy = make_policy("scripted", env)
    for _ in range(env.horizon):
        _, _, term, trunc, info = env.step(policy(env))
        if term or trunc:
            break
    assert info["is_success"] and abs(info["force"] - 1.0) < 0.1


def test_vector_env_steps_all_scenes_as_the_single_envs_would():
    vec = gym.make_vec("springmesh/ClothCornerLift-v0", num_envs=3,
                       vectorization_mode="vector_entry_point", workers=2, **SMALL)  # fmt: skip
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, info = vec.reset(seed=5)
    assert obs.shape == (3, *vec.single_observation_space.shape)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (4, 3, 5))
    for a in actions:
        obs, rew, term, trunc, info = vec.step(a)
    assert rew.shape == term.shape == trunc.shape == (3,)
    assert info["is_success"].shape == (3,) and info["_is_success"].all()
    for i in range(3):
        single = small("springmesh/ClothCornerLift-v0")
        single.reset(seed=5 + i)
        for a in actions:
            o, *_ = single.step(a[i])
        assert o.tobytes() == obs[i].tobytes()
    vec.close()


@pytest.mark.parametrize("mode", ["next_step", "same_step", "disabled"])
def test_vector_autoreset_modes(mode):
    vec = springmesh.envs.make_vector_env("springmesh/ClothFold-v0", 2, autoreset_mode=mode,
                                          horizon=2, **SMALL)  # fmt: skip
    first, _ = vec.reset(seed=0)
    zero = np.zeros((2, 5))
    vec.step(zero)
    obs, rew, term, trunc, info = vec.step(zero)
    assert trunc.all() and not term.any()
    if mode == "same_step":  # reset in the same step: the episode's last obs in the info
        assert info["_final_obs"].all() and info["final_obs"][0].shape == first[0].shape
        assert info["final_info"]["_metric"].all()
        obs, rew, term, trunc, _ = vec.step(zero)  # a new episode is under way
        assert not (term | trunc).any()
    elif mode == "next_step":
        obs, rew, term, trunc, _ = vec.step(zero)  # this step resets and reports nothing
        assert not (term | trunc).any() and (rew == 0).all()
    else:
        with pytest.raises(ParameterError, match="reset_mask"):
            vec.step(zero)
        obs, _ = vec.reset(options={"reset_mask": np.array([True, False])})
        vec.reset(options={"reset_mask": np.array([False, True])})
        vec.step(zero)
    vec.close()


def test_bad_settings_are_refused_by_name():
    with pytest.raises(ParameterError, match="colour"):
        make_env("springmesh/ClothFold-v0", colour="red")
    with pytest.raises(ParameterError, match="obs_mode"):
        make_env("springmesh/ClothFold-v0", obs_mode="depth")
    with pytest.raises(ParameterError, match="randomize"):
        make_env("springmesh/ClothFold-v0", randomize={"joint": (0, 1)})
    with pytest.raises(ParameterError, match="env id"):
        resolve_id("ClothTear")
    with pytest.raises(ParameterError, match="k"):
        make_env("springmesh/ClothFold-v0", material={"k": -1.0})


def test_bad_actions_are_refused_and_move_nothing():
    env = small("springmesh/ClothCornerLift-v0")
    env.reset(seed=0)
    t = env.sim.time
    for bad in ([0.0] * 4, [np.nan, 0, 0, 0, 0], "fast"):
        with pytest.raises(ParameterError, match="action"):
            env.step(bad)
    assert env.sim.time == t and env.steps == 0


def test_out_of_range_actions_are_clipped():
    a, b = small("springmesh/ClothCornerLift-v0"), small("springmesh/ClothCornerLift-v0")
    a.reset(seed=0)
    b.reset(seed=0)
    oa = a.step([5.0, -3.0, 2.0, 9.0, -4.0])[0]
    ob = b.step([1.0, -1.0, 1.0, 1.0, -1.0])[0]
    assert oa.tobytes() == ob.tobytes()


def test_an_engine_without_runtime_edits_cannot_crumple(monkeypatch):
    from springmesh.envs import tasks

    monkeypatch.setattr(tasks, "RuntimeEdits", type("Nothing", (), {}))
    with pytest.raises(UnsupportedSceneError, match="runtime edits"):
        small("springmesh/ClothFlatten-v0").reset(seed=0)


def test_an_engine_without_kinematic_bodies_is_refused_by_name(monkeypatch):
    from springmesh.envs import tools

    monkeypatch.setattr(tools, "KinematicBodies", type("Nothing", (), {}))
    with pytest.raises(UnsupportedSceneError, match="hand is made of kinematic bodies"):
        small("springmesh/ClothCornerLift-v0").reset(seed=0)


def test_cli_lists_and_runs(capsys):
    assert main(["env", "list", "--json"]) == 0
    ids = [r["id"] for r in json.loads(capsys.readouterr().out)]
    assert ids == list(ENV_IDS)
    args = ["env", "run", "ClothCornerLift", "--episodes", "2", "--num-envs", "2", "--json",
            "--set", "cells=[6,6]", "--set", "size=[0.3,0.3]"]  # fmt: skip
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["success_rate"] == 1.0 and out["episodes"] == 2
    for key in ("mean_metric", "mean_return", "env_steps_per_second"):
        assert isinstance(out[key], float)
    assert main(["env", "run", "ClothTear"]) == 2
    assert "env id" in capsys.readouterr().err
    assert main(["env", "run", "PadPress", "--set", "target_force=-1"]) == 2
    assert "target_force" in capsys.readouterr().err


def test_cli_writes_a_video(tmp_path, capsys):
    path = tmp_path / "fold.mp4"
    small = ["horizon=3", "cells=[4,4]", "width=64", "height=48"]
    args = ["env", "run", "ClothFold", "--episodes", "1", "--video", str(path)]
    args += [a for s in small for a in ("--set", s)]
    assert main(args) == 0
    assert path.stat().st_size > 0 and not list(tmp_path.glob("*.tmp*"))


_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-3, 300), st.floats(allow_nan=True),
    st.text(max_size=8), st.lists(st.integers(-2, 9), max_size=3),
)  # fmt: skip
_SETTINGS = ["cells", "size", "material", "gripper", "engine", "friction", "horizon",
             "action_repeat", "obs_mode", "keypoints", "width", "height", "render_mode",
             "randomize", "hand_speed", "yaw_speed", "squeeze", "grip_force", "lift",
             "target_force"]  # fmt: skip


@settings(max_examples=150)
@given(st.dictionaries(st.sampled_from(_SETTINGS), _VALUES, max_size=3))
def test_any_settings_make_an_env_or_a_parameter_error(kwargs):
    env_id = "springmesh/PadPress-v0" if "target_force" in kwargs else ENV_IDS[0]
    try:
        env = make_env(env_id, **kwargs)
    except ParameterError:
        return
    assert env.observation_space.shape and env.action_space.shape
