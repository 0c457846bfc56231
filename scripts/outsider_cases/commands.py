"""Outsider cases of the command line as a whole, of ``mjnav bench`` and of ``mjnav render``."""

from __future__ import annotations


from outsider_cases.kit import (
    BENCH, BENCH_PLUGIN, BENCH_PLUGIN_2W, Case, PLUGIN, RENDER, RENDER_PLUGIN, agent, cli, devnull_link,
    mkdir, mkfifo, mkfile, readonly_dir, setups, slug, truncated_weights,
)


def cli_cases() -> list[Case]:
    """The top-level parser."""
    return [
        cli("cli-help", "--help", expect="ok"),
        cli("cli-no-command", fragment="command"),
        cli("cli-unknown-command", "bogus", fragment="bogus"),
        cli("cli-unknown-flag", "bench", "--bogus", fragment="--bogus"),
        cli("cli-bench-help", "bench", "--help", expect="ok"),
    ]


def bench_cases() -> list[Case]:
    cases = [
        cli("bench-ok-astar-json-plot", *BENCH, "--json", "out.json", "--plot", "out.png", expect="ok",
            outputs=("out.json", "out.png")),
        cli("bench-ok-json-overwrites-file", *BENCH, "--json", "out.json", expect="ok", outputs=("out.json",),
            setup=mkfile("out.json", "old\n")),
        cli("bench-ok-plot-svg", *BENCH, "--plot", "out.svg", expect="ok", outputs=("out.svg",)),
        cli("bench-ok-step-timeout-0", *BENCH, "--agent-step-timeout", "0", expect="ok"),
        cli("bench-ok-mujoco-gl-off", *BENCH, env={"MUJOCO_GL": "off"}, expect="ok"),
        cli("bench-ok-tier-all-plugin", "bench", "--tier", "all", "--agents", PLUGIN, "--episodes", "1",
            "--no-progress", setup=agent(), expect="ok"),
        cli("bench-ok-workers-huge", *BENCH, "--workers", "1000", expect="ok",
            unsure="a --workers far above the work could also be refused; capping it is fine"),
        # tiers
        cli("bench-tier-unknown", *BENCH, "--tier", "bogus", fragment="bogus"),
        cli("bench-tier-empty", *BENCH, "--tier", "", fragment="tier"),
        cli("bench-tier-bad-version", *BENCH, "--tier", "low-v9", fragment="low-v9"),
        cli("bench-tier-uppercase", *BENCH, "--tier", "LOW", fragment="LOW"),
        cli("bench-tier-comma-list", *BENCH, "--tier", "low,medium", fragment="low,medium"),
        # agents
        cli("bench-agent-unknown", *BENCH, "--agents", "bogus", fragment="bogus"),
        cli("bench-agents-empty", *BENCH, "--agents", "", fragment="agent"),
        cli("bench-agents-only-commas", *BENCH, "--agents", ",,", fragment="agent"),
        cli("bench-agents-duplicate", *BENCH, "--agents", "astar,astar", fragment="astar"),
        cli("bench-agents-duplicate-spaced", *BENCH, "--agents", "astar, astar", fragment="astar"),
        cli("bench-agent-and-agents", *BENCH, "--agent", "reactive", fragment="--agent",
            unsure="README does not say; giving both --agent and --agents silently keeps one"),
        cli("bench-dqn-weights-missing", *BENCH, "--agents", "dqn@missing.pt", fragment="missing.pt"),
        cli("bench-dqn-weights-empty-path", *BENCH, "--agents", "dqn@", fragment="dqn@"),
        cli("bench-dqn-weights-not-torch", *BENCH, "--agents", "dqn@bad.pt", setup=mkfile("bad.pt"),
            fragment="bad.pt"),
        cli("bench-dqn-weights-truncated", *BENCH, "--agents", "dqn@cut.pt", setup=truncated_weights("cut.pt"),
            fragment="cut.pt"),
        cli("bench-dqn-weights-dir", *BENCH, "--agents", "dqn@wdir", setup=mkdir("wdir"), fragment="wdir"),
        # plug-in loading
        cli("bench-plugin-spec-no-factory", *BENCH, "--agents", "sweep_agent:", setup=agent(), fragment="factory"),
        cli("bench-plugin-spec-no-module", *BENCH, "--agents", ":make", setup=agent(), fragment="factory"),
        cli("bench-plugin-module-missing", *BENCH, "--agents", "no_such_module_xyz:make",
            fragment="no_such_module_xyz"),
        cli("bench-plugin-factory-missing", *BENCH, "--agents", "sweep_agent:nope", setup=agent(),
            fragment="nope"),
        cli("bench-plugin-factory-not-callable", *BENCH, "--agents", PLUGIN, setup=agent(factory="not-callable"),
            fragment="make"),
        cli("bench-plugin-factory-raises", *BENCH, "--agents", PLUGIN, setup=agent(factory="raises"),
            fragment="raised"),
        cli("bench-plugin-factory-returns-none", *BENCH, "--agents", PLUGIN, setup=agent(factory="returns-none"),
            fragment="NoneType"),
        cli("bench-plugin-factory-returns-int", *BENCH, "--agents", PLUGIN, setup=agent(factory="returns-int"),
            fragment="int"),
        cli("bench-plugin-factory-sys-exit-0", *BENCH, "--agents", PLUGIN, setup=agent(factory="sys-exit-0"),
            fragment="exit"),
        cli("bench-plugin-factory-hang", *BENCH, "--agents", PLUGIN, "--agent-step-timeout", "2",
            setup=agent(factory="hang"), timeout=30,
            unsure="--agent-step-timeout speaks of steps; a factory that hangs may be out of its scope"),
        cli("bench-plugin-import-raises", *BENCH, "--agents", PLUGIN, setup=agent(prelude="raise"),
            fragment="import"),
        cli("bench-plugin-import-sys-exit-0", *BENCH, "--agents", PLUGIN, setup=agent(prelude="sys-exit-0"),
            fragment="sweep_agent"),
        cli("bench-plugin-syntax-error", *BENCH, "--agents", PLUGIN, setup=agent(prelude="syntax-error"),
            fragment="SyntaxError"),
        cli("bench-plugin-factory-without-tier", *BENCH, "--agents", PLUGIN, setup=agent(factory="no-tier"),
            expect="ok"),
        cli("bench-plugin-thread-left-running", *BENCH, "--agents", PLUGIN, setup=agent(factory="thread"),
            expect="ok", timeout=30,
            unsure="a plug-in's non-daemon thread keeps a plain Python process alive; should mjnav exit anyway?"),
    ]
    # A plug-in that misbehaves while it drives, in a single-process bench (--episodes 1).
    misbehaviours = {
        "raise": "raise", "sys-exit-0": "exit", "sys-exit-1": "exit", "sys-exit-msg": "exit",
        "os-exit-0": None, "os-exit-3": None, "sigkill-self": None, "keyboard-interrupt": None,
        "float": "float", "nan": "nan", "bool": "bool", "two-hot": "one-hot", "zero-hot": "one-hot",
        "nan-hot": "one-hot", "wrong-shape": "shape", "shape-1x1": "shape", "shape-5": "shape",
        "out-of-range": "7", "negative": "-1", "complex": "action", "no-action-key": "action",
        "return-none": "action", "return-int": "action",
    }
    for act, fragment in misbehaviours.items():
        unsure = ""
        if act in ("os-exit-0", "os-exit-3"):
            unsure = "os._exit in a single-process bench was a known gap; the new supervisor should make it one line"
        if act == "sigkill-self":
            unsure = "README: a child killed by SIGKILL is one line and status 137, even when the agent sent it"
        if act == "keyboard-interrupt":
            unsure = "an agent raising KeyboardInterrupt may be reported as an interruption (exit 130)"
        cases.append(cli(f"bench-plugin-{act}", *BENCH_PLUGIN, setup=agent(act, at_step=2), fragment=fragment,
                         unsure=unsure, status=137 if act == "sigkill-self" else 2))
    cases += [
        cli("bench-plugin-raise-in-reset", *BENCH_PLUGIN, setup=agent(reset="raise"), fragment="reset"),
        cli("bench-plugin-sys-exit-in-reset", *BENCH_PLUGIN, setup=agent(reset="sys-exit-0"), fragment="exit"),
        cli("bench-plugin-hang-in-reset", *BENCH_PLUGIN, "--agent-step-timeout", "1", setup=agent(reset="hang"),
            fragment="reset", timeout=60),
        cli("bench-plugin-hang-sleep", *BENCH_PLUGIN, "--agent-step-timeout", "1",
            setup=agent("hang-sleep", at_step=3), fragment="1", timeout=60),
        cli("bench-plugin-hang-busy", *BENCH_PLUGIN, "--agent-step-timeout", "1",
            setup=agent("hang-busy", at_step=3), fragment="1", timeout=60),
        cli("bench-plugin-ok-stop", *BENCH_PLUGIN, setup=agent(), expect="ok"),
    ]
    for act in ("numpy-int", "shape-1", "onehot-long", "onehot-bool", "onehot-float"):
        cases.append(cli(f"bench-plugin-valid-{act}", *BENCH_PLUGIN, setup=agent(act), expect="ok",
                         unsure="README: 'an exact one-hot of 4'; a float one-hot may count as a float"
                         if act == "onehot-float" else ""))
    # The same with two worker processes, where a dead worker must be reported.
    for act in ("raise", "os-exit-0", "sigkill-self"):
        cases.append(cli(f"bench-workers2-plugin-{act}", *BENCH_PLUGIN_2W, setup=agent(act, at_step=2)))
    cases.append(cli("bench-workers2-plugin-hang", *BENCH_PLUGIN_2W, "--agent-step-timeout", "1",
                     setup=agent("hang-sleep", at_step=2), timeout=60))
    cases.append(cli("bench-ray-plugin-os-exit-0", *BENCH_PLUGIN_2W, "--backend", "ray",
                     setup=agent("os-exit-0", at_step=2), timeout=240))
    # Numbers.
    for flag, values in {"--episodes": ("0", "-1", "abc", "inf", "101"), "--workers": ("0", "abc", "2.5"),
                         "--agent-step-timeout": ("-1", "nan", "inf")}.items():
        for value in values:
            name = slug(value)
            unsure = "101 is past the 100-episode set: refuse, or run 100 and say so?" if value == "101" else ""
            cases.append(cli(f"bench{flag[1:]}-{name}", *BENCH, flag, value, fragment=flag, unsure=unsure,
                             timeout=180 if value == "101" else 120))
    cases += [
        cli("bench-backend-unknown", *BENCH, "--backend", "bogus", fragment="--backend"),
        cli("bench-backend-empty", *BENCH, "--backend", "", fragment="--backend"),
        cli("bench-address-without-ray", *BENCH, "--address", "127.0.0.1:6379", fragment="--address"),
        cli("bench-ray-dead-address", *BENCH, "--backend", "ray", "--address", "127.0.0.1:1", fragment="127.0.0.1",
            timeout=150),
        cli("bench-ray-bad-address", *BENCH, "--backend", "ray", "--address", "not a host", fragment="address",
            timeout=150),
    ]
    # Output paths.
    cases += [
        cli("bench-json-is-dir", *BENCH, "--json", "adir", setup=mkdir("adir"), fragment="directory"),
        cli("bench-json-missing-parent", *BENCH, "--json", "nope/out.json", fragment="nope"),
        cli("bench-json-parent-is-file", *BENCH, "--json", "afile/out.json", setup=mkfile("afile"),
            fragment="afile"),
        cli("bench-json-grandparent-is-file", *BENCH, "--json", "afile/sub/out.json", setup=mkfile("afile"),
            fragment="afile"),
        cli("bench-json-fifo", *BENCH, "--json", "fifo.json", setup=mkfifo("fifo.json"), fragment="fifo.json",
            timeout=60),
        cli("bench-json-devnull-link", *BENCH, "--json", "null.json", setup=devnull_link("null.json"),
            fragment="null.json"),
        cli("bench-json-empty", *BENCH, "--json", "", fragment="--json"),
        cli("bench-json-readonly-dir", *BENCH, "--json", "ro/out.json", setup=readonly_dir("ro"),
            fragment="ro", needs_non_root=True),
        cli("bench-json-dir-replaced-by-file-meanwhile", *BENCH_PLUGIN, "--json", "outdir/out.json",
            setup=setups(mkdir("outdir"), agent("file-over-json-dir")), env={"TMPDIR": "{tmp}"},
            fragment="saved to"),
        cli("bench-plot-unknown-ext", *BENCH, "--plot", "out.xyz", fragment=".xyz"),
        cli("bench-plot-no-ext", *BENCH, "--plot", "out", fragment="--plot"),
        cli("bench-plot-is-dir", *BENCH, "--plot", "pdir.png", setup=mkdir("pdir.png"), fragment="directory"),
        cli("bench-plot-missing-parent", *BENCH, "--plot", "nope/out.png", fragment="nope"),
        cli("bench-plot-parent-is-file", *BENCH, "--plot", "afile/out.png", setup=mkfile("afile"),
            fragment="afile"),
        cli("bench-plot-readonly-dir", *BENCH, "--plot", "ro/out.png", setup=readonly_dir("ro"), fragment="ro",
            needs_non_root=True),
        cli("bench-plot-empty", *BENCH, "--plot", "", fragment="--plot"),
        # videos
        cli("bench-video-dir-is-file", *BENCH, "--video-dir", "afile", setup=mkfile("afile"), fragment="afile"),
        cli("bench-video-dir-parent-is-file", *BENCH, "--video-dir", "afile/v", setup=mkfile("afile"),
            fragment="afile"),
        cli("bench-videos-negative", *BENCH, "--video-dir", "v", "--videos", "-1", fragment="--videos"),
        cli("bench-videos-without-dir", *BENCH, "--videos", "2", fragment="--video-dir"),
        cli("bench-videos-not-int", *BENCH, "--video-dir", "v", "--videos", "abc", fragment="--videos"),
        cli("bench-video-view-unknown", *BENCH, "--video-dir", "v", "--video-view", "bogus",
            fragment="--video-view"),
        cli("bench-video-gl-off", *BENCH, "--video-dir", "v", env={"MUJOCO_GL": "off"}, fragment="MUJOCO_GL"),
        cli("bench-video-dir-readonly", *BENCH, "--video-dir", "ro/v", setup=readonly_dir("ro"), fragment="ro",
            needs_non_root=True),
        cli("bench-ok-video", "bench", "--tier", "low", "--agents", PLUGIN, "--episodes", "1", "--no-progress",
            "--video-dir", "v", "--video-view", "top", setup=agent(), expect="ok", outputs=("v/*.mp4",),
            timeout=180),
        # MUJOCO_GL
        cli("bench-gl-bogus", *BENCH, env={"MUJOCO_GL": "bogus"}, fragment="MUJOCO_GL"),
        cli("bench-gl-uppercase", *BENCH, env={"MUJOCO_GL": "EGL"}, fragment="MUJOCO_GL"),
        cli("bench-gl-osmesa-missing", *BENCH, env={"MUJOCO_GL": "osmesa"}, fragment="osmesa",
            unsure="OSMesa is not installed here; a bench does not render, so it might also be allowed to run"),
    ]
    return cases


def render_cases() -> list[Case]:
    cases = [
        cli("render-ok-plugin-stop", *RENDER_PLUGIN, setup=agent(), expect="ok", outputs=("out.mp4",),
            timeout=180),
        cli("render-ok-plugin-seed", *RENDER_PLUGIN, "--seed", "5", setup=agent(), expect="ok",
            outputs=("out.mp4",), timeout=180),
        cli("render-missing-out", "render", "--tier", "low-v1", "--agent", "astar", fragment="--out"),
        cli("render-out-avi", *RENDER, "--out", "out.avi", fragment=".mp4"),
        cli("render-out-no-ext", *RENDER, "--out", "out", fragment=".mp4"),
        cli("render-out-is-dir", *RENDER, "--out", "d.mp4", setup=mkdir("d.mp4"), fragment="directory"),
        cli("render-out-missing-parent", *RENDER, "--out", "nope/out.mp4", fragment="nope"),
        cli("render-out-parent-is-file", *RENDER, "--out", "afile/out.mp4", setup=mkfile("afile"),
            fragment="afile"),
        cli("render-out-empty", *RENDER, "--out", "", fragment="--out"),
        cli("render-out-fifo", *RENDER, "--out", "f.mp4", setup=mkfifo("f.mp4"), fragment="f.mp4", timeout=60),
        cli("render-out-devnull-link", *RENDER, "--out", "n.mp4", setup=devnull_link("n.mp4"), fragment="n.mp4"),
        cli("render-out-readonly-dir", *RENDER, "--out", "ro/out.mp4", setup=readonly_dir("ro"), fragment="ro",
            needs_non_root=True),
        cli("render-tier-all", *RENDER, "--tier", "all", fragment="all"),
        cli("render-tier-unknown", *RENDER, "--tier", "bogus", fragment="bogus"),
        cli("render-agent-unknown", *RENDER, "--agent", "bogus", fragment="bogus"),
        cli("render-view-unknown", *RENDER, "--view", "bogus", fragment="--view"),
        cli("render-gl-off", *RENDER, env={"MUJOCO_GL": "off"}, fragment="MUJOCO_GL"),
        cli("render-gl-bogus", *RENDER, env={"MUJOCO_GL": "bogus"}, fragment="MUJOCO_GL"),
        cli("render-gl-osmesa-missing", *RENDER, env={"MUJOCO_GL": "osmesa"}, fragment="osmesa"),
        cli("render-gl-glfw-no-display", *RENDER, env={"MUJOCO_GL": "glfw", "DISPLAY": None}, fragment="glfw"),
    ]
    for flag, values in {"--width": ("0", "161", "100000", "abc"), "--height": ("0",),
                         "--fps": ("0", "nan"), "--episode": ("-1", "100"), "--seed": (str(2**40),),
                         "--agent-step-timeout": ("nan",)}.items():
        for value in values:
            name = slug(value)
            cases.append(cli(f"render{flag[1:]}-{name}", *RENDER, flag, value, fragment=flag))
    # A plug-in that misbehaves mid-video: one line, exit 2, and no .out.XXXX.partial.mp4 left.
    for act, at_step in (("raise", 3), ("sys-exit-0", 3), ("os-exit-0", 3), ("sigkill-self", 3), ("nan", 3),
                         ("bool", 0), ("wrong-shape", 3), ("no-action-key", 3)):
        cases.append(cli(f"render-plugin-{act}", *RENDER_PLUGIN, setup=agent(act, at_step=at_step),
                         status=137 if act == "sigkill-self" else 2,
                         unsure="README: a child killed by SIGKILL is one line and status 137, even when the agent "
                                "sent it" if act == "sigkill-self" else ""))
    cases += [
        cli("render-plugin-hang", *RENDER_PLUGIN, "--agent-step-timeout", "1", setup=agent("hang-sleep", 3),
            timeout=60),
        cli("render-plugin-raise-in-reset", *RENDER_PLUGIN, setup=agent(reset="raise"), fragment="reset"),
        cli("render-plugin-factory-raises", *RENDER_PLUGIN, setup=agent(factory="raises"), fragment="raised"),
        cli("render-plugin-module-missing", *RENDER, "--agent", "no_such_module_xyz:make",
            fragment="no_such_module_xyz"),
    ]
    return cases
