"""Outsider cases of ``mjnav perf``, ``mjnav train``, ``mjnav episodes`` and the Python API."""

from __future__ import annotations


from outsider_cases.kit import (
    Case, EPISODES, PERF, QTRAIN, TRAIN, api, cli, corrupt_run, devnull_link, episode_set_copy, mkdir,
    mkfifo, mkfile, readonly_dir, run_copy, slug,
)


def perf_cases() -> list[Case]:
    cases = [
        cli("perf-ok-json", *PERF, "--json", "perf.json", expect="ok", outputs=("perf.json",)),
        cli("perf-ok-gl-off", *PERF, env={"MUJOCO_GL": "off"}, expect="ok"),
        cli("perf-tier-unknown", *PERF, "--tier", "bogus", fragment="bogus"),
        cli("perf-json-is-dir", *PERF, "--json", "adir", setup=mkdir("adir"), fragment="directory"),
        cli("perf-json-missing-parent", *PERF, "--json", "nope/p.json", fragment="nope"),
        cli("perf-json-parent-is-file", *PERF, "--json", "afile/p.json", setup=mkfile("afile"), fragment="afile"),
        cli("perf-json-fifo", *PERF, "--json", "fifo.json", setup=mkfifo("fifo.json"), fragment="fifo.json",
            timeout=60),
        cli("perf-json-devnull-link", *PERF, "--json", "null.json", setup=devnull_link("null.json"),
            fragment="null.json"),
        cli("perf-json-empty", *PERF, "--json", "", fragment="--json"),
        cli("perf-json-readonly-dir", *PERF, "--json", "ro/p.json", setup=readonly_dir("ro"), fragment="ro",
            needs_non_root=True),
        cli("perf-train-frames-zero", *PERF, "--train", "--frames", "0", fragment="--frames"),
        cli("perf-gl-bogus", *PERF, env={"MUJOCO_GL": "bogus"}, fragment="MUJOCO_GL"),
    ]
    for flag, values in {"--steps": ("0", "abc"), "--beams": ("0", "-1", "100000"), "--seed": ("-1",),
                         }.items():
        for value in values:
            name = slug(value)
            cases.append(cli(f"perf{flag[1:]}-{name}", *PERF, flag, value, fragment=flag))
    return cases


def train_cases() -> list[Case]:
    cases = [
        cli("train-ok-dqn-tiny", *TRAIN, expect="ok", outputs=("run/checkpoint/last.pt",), timeout=180),
        cli("train-ok-dqn-time-limit", *TRAIN, "--episodes", "2000", "--time-limit", "1", expect="ok",
            outputs=("run/checkpoint/last.pt",), timeout=180),
        cli("train-ok-qlearning", *QTRAIN, expect="ok", outputs=("qrun/*.npz",)),
        cli("train-ok-eval-episodes-0", *TRAIN, "--eval-episodes", "0", expect="ok",
            unsure="0 turns validation off (the trainer checks >= 0); --help does not say so"),
        cli("train-ok-resume-more-episodes", "train", "--resume", "run", "--episodes", "3", "--no-progress",
            setup=run_copy(), expect="ok", timeout=180),
        cli("train-agent-unknown", *TRAIN, "--agent", "bogus", fragment="bogus"),
        cli("train-tier-unknown", *TRAIN, "--tier", "bogus", fragment="bogus"),
        cli("train-preset-unknown", *TRAIN, "--preset", "bogus", fragment="bogus"),
        cli("train-out-is-file", *TRAIN, setup=mkfile("run"), fragment="run"),
        cli("train-out-parent-is-file", *TRAIN, "--out", "afile/run", setup=mkfile("afile"), fragment="afile"),
        cli("train-out-existing-run", *TRAIN, setup=run_copy(), fragment="run"),
        cli("train-out-nonempty-dir", *TRAIN, setup=mkfile("run/notes.txt", "mine\n"), fragment="run",
            unsure="a non-empty directory that is not a run: refusing protects the user's files"),
        cli("train-out-readonly", *TRAIN, "--out", "ro/run", setup=readonly_dir("ro"), fragment="ro",
            needs_non_root=True),
        cli("train-resume-missing", "train", "--resume", "nope", "--no-progress", fragment="nope"),
        cli("train-resume-is-file", "train", "--resume", "afile", "--no-progress", setup=mkfile("afile"),
            fragment="afile"),
        cli("train-resume-no-checkpoint", "train", "--resume", "empty", "--no-progress", setup=mkdir("empty"),
            fragment="empty"),
        cli("train-resume-corrupt-checkpoint", "train", "--resume", "run", "--no-progress", setup=corrupt_run(),
            fragment="run"),
        cli("train-resume-other-tier", "train", "--resume", "run", "--tier", "medium-v1", "--no-progress",
            setup=run_copy(), fragment="tier"),
        cli("train-resume-same-tier-bare-name", "train", "--resume", "run", "--tier", "low", "--no-progress",
            setup=run_copy(), fragment="tier",
            unsure="the run trains low-v1; bare 'low' means low-v2, so this is a contradiction too"),
        cli("train-resume-other-seed", "train", "--resume", "run", "--seed", "3", "--no-progress",
            setup=run_copy(), fragment="seed"),
        cli("train-resume-with-lr", "train", "--resume", "run", "--lr", "0.01", "--no-progress", setup=run_copy(),
            fragment="--lr"),
        cli("train-resume-with-out", "train", "--resume", "run", "--out", "other", "--no-progress",
            setup=run_copy(), fragment="--out"),
        cli("train-resume-qlearning", "train", "--agent", "qlearning", "--resume", "run", "--no-progress",
            setup=run_copy(), fragment="dqn"),
        cli("train-resume-fewer-episodes", "train", "--resume", "run", "--episodes", "1", "--no-progress",
            setup=run_copy(), fragment="episodes",
            unsure="asking a 2-episode run for 1 episode: an error, or a no-op that says so?"),
        cli("train-publish-resume-missing", "train", "--publish", "--resume", "nope", "--no-progress",
            fragment="nope"),
        cli("train-logger-tensorboard-missing", *TRAIN, "--logger", "tensorboard", fragment="tensorboard"),
        cli("train-collector-ray-zero-collectors", *TRAIN, "--collector", "ray", "--collectors", "0",
            fragment="collectors", timeout=150),
        cli("train-frames-per-batch-not-multiple", *TRAIN, "--num-envs", "8", "--frames-per-batch", "10",
            fragment="frames"),
        cli("train-batch-larger-than-buffer", *TRAIN, "--batch-size", "64", "--buffer-size", "10",
            fragment="buffer", unsure="a replay buffer smaller than one mini-batch: refused or sampled with repeats?"),
        cli("train-eps-end-above-init", *TRAIN, "--eps-init", "0.1", "--eps-end", "0.5", fragment="eps",
            unsure="a floor above the start value: refused, or epsilon stays at 0.5?"),
        cli("train-gl-bogus", *TRAIN, env={"MUJOCO_GL": "bogus"}, fragment="MUJOCO_GL"),
        cli("train-qlearning-with-lr", *QTRAIN, "--lr", "0.01", fragment="dqn"),
        cli("train-qlearning-publish", *QTRAIN, "--publish", fragment="dqn"),
        cli("train-qlearning-episodes-zero", *QTRAIN, "--episodes", "0", fragment="--episodes"),
        cli("train-qlearning-out-is-file", *QTRAIN, setup=mkfile("qrun"), fragment="qrun"),
        cli("train-qlearning-tier-unknown", *QTRAIN, "--tier", "bogus", fragment="bogus"),
    ]
    bad = {
        "--episodes": ("0", "-1"), "--seed": ("-1", str(2**40)), "--time-limit": ("-1", "nan", "inf"),
        "--max-steps": ("0",), "--lr": ("0", "inf", "nan"), "--gamma": ("1.5", "nan"), "--batch-size": ("0",),
        "--buffer-size": ("0",), "--hidden": ("0", "abc"), "--eps-init": ("1.5",), "--eps-end": ("-0.1",),
        "--eps-decay": ("0", "1.5"), "--target-update-interval": ("0",), "--utd-ratio": ("inf", "nan", "-1"),
        "--double-dqn": ("maybe",), "--loss-function": ("bogus",), "--grad-clip": ("-1",), "--n-steps": ("0",),
        "--target-update": ("bogus",), "--tau": ("1.5",), "--per-alpha": ("-1",), "--per-beta": ("2",),
        "--reward-scale": ("0", "nan"), "--frame-stack": ("0",), "--learning-starts": ("-1",), "--num-envs": ("0",),
        "--frames-per-batch": ("0",), "--checkpoint-every": ("0",), "--eval-every": ("0",),
        "--eval-episodes": ("1000",), "--eval-tiers": ("bogus",), "--logger": ("bogus",),
        "--collector": ("bogus",),
    }
    for flag, values in bad.items():
        for value in values:
            name = slug(value)
            cases.append(cli(f"train{flag[1:]}-{name}", *TRAIN, flag, value, fragment=flag.lstrip("-").split("-")[0],
                             timeout=150))
    return cases


def episodes_cases() -> list[Case]:
    return [
        cli("episodes-ok-write", *EPISODES, "--episodes", "3", expect="ok", outputs=("sets/low-v1.json",)),
        cli("episodes-ok-check-installed", "episodes", "--check", "--tier", "low-v1", expect="ok"),
        cli("episodes-ok-check-copy", "episodes", "--check", "--tier", "low-v1", "--dir", "sets",
            setup=episode_set_copy("sets"), expect="ok"),
        cli("episodes-split-unknown", *EPISODES, "--split", "bogus", fragment="bogus"),
        cli("episodes-tier-unknown", *EPISODES, "--tier", "bogus", fragment="bogus"),
        cli("episodes-episodes-zero", *EPISODES, "--episodes", "0", fragment="--episodes"),
        cli("episodes-episodes-negative", *EPISODES, "--episodes", "-1", fragment="--episodes"),
        cli("episodes-episodes-abc", *EPISODES, "--episodes", "abc", fragment="--episodes"),
        cli("episodes-dir-is-file", *EPISODES, "--episodes", "3", "--dir", "afile", setup=mkfile("afile"),
            fragment="afile"),
        cli("episodes-dir-parent-is-file", *EPISODES, "--episodes", "3", "--dir", "afile/sets",
            setup=mkfile("afile"), fragment="afile"),
        cli("episodes-dir-empty-string", *EPISODES, "--episodes", "3", "--dir", "", fragment="--dir",
            unsure="'' could mean the current directory; an empty path is more likely a mistake"),
        cli("episodes-dir-readonly", *EPISODES, "--episodes", "3", "--dir", "ro", setup=readonly_dir("ro"),
            fragment="ro", needs_non_root=True),
        cli("episodes-write-existing", *EPISODES, "--episodes", "3", setup=episode_set_copy("sets"),
            fragment="low-v1"),
        cli("episodes-overwrite-published", *EPISODES, "--episodes", "3", "--overwrite",
            setup=episode_set_copy("sets"), fragment="publish",
            unsure="--help: --overwrite is 'only for a version that was never published'; low-v1 is published, "
                   "but this copy is outside the installed folder"),
        cli("episodes-check-dir-missing", "episodes", "--check", "--tier", "low-v1", "--dir", "nope",
            fragment="nope"),
        cli("episodes-check-dir-empty", "episodes", "--check", "--tier", "low-v1", "--dir", "empty",
            setup=mkdir("empty"), fragment="low-v1"),
        cli("episodes-check-dir-is-file", "episodes", "--check", "--tier", "low-v1", "--dir", "afile",
            setup=mkfile("afile"), fragment="afile"),
        cli("episodes-check-corrupt-json", "episodes", "--check", "--tier", "low-v1", "--dir", "sets",
            setup=episode_set_copy("sets", how="corrupt"), fragment="low-v1"),
        cli("episodes-check-tampered-fingerprint", "episodes", "--check", "--tier", "low-v1", "--dir", "sets",
            setup=episode_set_copy("sets", how="tamper"), fragment="obstacles"),
        cli("episodes-check-split-unknown", "episodes", "--check", "--tier", "low-v1", "--split", "train",
            fragment="train"),
        cli("episodes-gl-bogus", *EPISODES, env={"MUJOCO_GL": "bogus"}, fragment="MUJOCO_GL"),
    ]


def api_cases() -> list[Case]:
    bad_overrides = {
        "arena-size-negative": "arena_size=-1", "arena-size-nan": "arena_size=float('nan')",
        "physics-dt-zero": "physics_dt=0.0", "control-dt-not-multiple": "control_dt=0.015",
        "n-static-huge": "n_static=5000", "n-static-negative": "n_static=-1", "n-static-float": "n_static=2.5",
        "n-moving-negative": "n_moving=-1", "max-steps-zero": "max_steps=0",
        "goal-distance-reversed": "goal_distance=(18.0, 8.0)", "goal-distance-beyond-arena":
        "goal_distance=(50.0, 60.0)", "moving-speed-negative": "moving_speed=(-1.0, 1.0)",
        "unknown-field": "bogus_field=1", "lidar-beams-zero": "lidar={'beams': 0}",
        "lidar-beams-huge": "lidar={'beams': 100000}", "lidar-unknown-key": "lidar={'bogus': 1}",
        "robot-wheel-radius-zero": "robot={'wheel_radius': 0.0}", "reward-goal-nan": "reward={'goal': float('nan')}",
        "tip-limit-zero": "tip_limit_deg=0.0",
    }
    cases = [
        api(f"api-make-env-{name}", f"env = mjnav.make_env('low', seed=0, {override})\nenv.reset()\nenv.step(0)",
            fragment=override.split("=")[0])
        for name, override in bad_overrides.items()
    ]
    bad_calls = {
        "tier-unknown": "'bogus'", "tier-none": "None", "seed-negative": "'low', seed=-1",
        "seed-huge": "'low', seed=2**40", "seed-str": "'low', seed='abc'",
        "world-seeds-negative": "'low', world_seeds=[-1]", "world-seeds-empty": "'low', world_seeds=[]",
        "perception-unknown": "'low', perception=('bogus',)",
    }
    for name, args in bad_calls.items():
        cases.append(api(f"api-make-env-{name}", f"env = mjnav.make_env({args})\nenv.reset()\nenv.step(0)",
                         unsure="world_seeds=[] might mean 'no fixed worlds' (the default), not a mistake"
                         if name == "world-seeds-empty" else ""))
    cases += [
        api("api-make-env-ok-override", "env = mjnav.make_env('low', seed=0, n_moving=0, lidar={'beams': 36})\n"
            "env.reset()\nenv.step(0)", expect="ok"),
        api("api-make-env-ok-perception-str", "env = mjnav.make_env('low', perception='proprio')\nenv.reset()",
            expect="ok"),
    ]
    bad_actions = {"float": "2.0", "nan": "float('nan')", "bool": "True", "two-hot": "[1, 1, 0, 0]",
                   "out-of-range": "4", "negative": "-1", "str": "'0'", "none": "None",
                   "matrix": "np.zeros((2, 2), dtype=int)"}
    for name, action in bad_actions.items():
        cases.append(api(f"api-env-step-{name}", f"env = mjnav.make_env('low', seed=0)\nenv.reset()\n"
                                                 f"env.step({action})", fragment="action"))
    cases.append(api("api-env-step-ok-numpy-int", "env = mjnav.make_env('low', seed=0)\nenv.reset()\n"
                     "env.step(np.int64(2))", expect="ok"))
    # README, Actions: "Anything but an integer 0..3 raises MjnavError" (one-hots are for agents' TensorDicts).
    for name, action in {"onehot-tensor": "torch.tensor([0, 0, 1, 0])",
                         "onehot-bool": "np.array([False, True, False, False])",
                         "tensor-shape-1": "torch.tensor([2])"}.items():
        cases.append(api(f"api-env-step-{name}", f"env = mjnav.make_env('low', seed=0)\nenv.reset()\n"
                                                 f"env.step({action})", fragment="action",
                         unsure="README's Actions section: env.step takes 'an integer 0..3'; the agent contract "
                                "accepts one-hots and shape-(1,) tensors in a policy's TensorDict"))
    torchrl_calls = {"num-envs-zero": "'low', num_envs=0", "num-envs-negative": "'low', num_envs=-1",
                     "num-envs-float": "'low', num_envs=1.5", "tier-list-wrong-length": "['low', 'high'], num_envs=3",
                     "tier-unknown": "'bogus'", "override-bad": "'low', arena_size=-1"}
    for name, args in torchrl_calls.items():
        cases.append(api(f"api-torchrl-{name}", f"env = mjnav.make_torchrl_env({args})\nenv.reset()"))
    cases += [
        api("api-torchrl-ok-two-envs", "env = mjnav.make_torchrl_env('low', num_envs=2)\nenv.rand_step(env.reset())",
            expect="ok"),
        api("api-torchrl-step-two-hot-action", "env = mjnav.make_torchrl_env('low')\ntd = env.reset()\n"
            "td['action'] = torch.tensor([1, 1, 0, 0])\nenv.step(td)", fragment="action"),
        api("api-torchrl-step-float-action", "env = mjnav.make_torchrl_env('low')\ntd = env.reset()\n"
            "td['action'] = torch.tensor(2.5)\nenv.step(td)", fragment="action"),
    ]
    gym_catch = "(MjnavError, gymnasium.error.Error)"
    gym = "import gymnasium\nimport mjnav.envs.gym_env\n"
    cases += [
        api("api-gym-ok", gym + "env = gymnasium.make('mjnav/Navigate-low-v2')\nenv.reset(seed=0)\nenv.step(0)",
            expect="ok"),
        api("api-gym-unknown-tier", gym + "gymnasium.make('mjnav/Navigate-bogus-v1')", catch=gym_catch),
        api("api-gym-unknown-version", gym + "gymnasium.make('mjnav/Navigate-high-v9')", catch=gym_catch),
        api("api-gym-bad-override", gym + "env = gymnasium.make('mjnav/Navigate-low-v2', arena_size=-1)\n"
            "env.reset(seed=0)", catch=gym_catch, fragment="arena_size"),
        api("api-gym-step-out-of-range", gym + "env = gymnasium.make('mjnav/Navigate-low-v2')\nenv.reset(seed=0)\n"
            "env.step(7)", catch=gym_catch),
        api("api-gym-step-float", gym + "env = gymnasium.make('mjnav/Navigate-low-v2')\nenv.reset(seed=0)\n"
            "env.step(2.0)", catch=gym_catch),
        api("api-gym-reset-bad-seed", gym + "env = gymnasium.make('mjnav/Navigate-low-v2')\nenv.reset(seed=-1)",
            catch=gym_catch, unsure="gymnasium itself may refuse the seed with its own error type"),
        api("api-generate-world-bad-seed", "from mjnav.sim.world import generate_world\n"
            "from mjnav.sim.tiers import resolve_tier\ngenerate_world(resolve_tier('low'), -1)"),
    ]
    return cases
