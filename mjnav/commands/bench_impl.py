"""What ``mjnav bench`` does once its arguments are parsed (:func:`run`): the heavy half of
:mod:`mjnav.commands.bench`, which imports this module only when the command runs."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time

import torch

from mjnav import provenance
from mjnav.agents.registry import SHIPPED_AGENTS, available_agents
from mjnav.commands.video_options import record_videos_for_bench, videos_requested
from mjnav.errors import MjnavError
from mjnav.eval import bench, ray_backend
from mjnav.eval.rollout import DEFAULT_AGENT_STEP_TIMEOUT_S, check_step_timeout
from mjnav.io import check_output_dir, check_output_path
from mjnav.sim.tiers import expand_tiers
from mjnav.tools.report_html import report_for_bench


def _positive_int(text, what: str) -> int:
    try:
        value = int(str(text))
    except ValueError:
        raise MjnavError(f"{what} must be a positive integer, got {text!r}") from None
    if value < 1:
        raise MjnavError(f"{what} must be a positive integer, got {text!r}")
    return value


def run(args) -> int:
    """Run the bench and print the tables."""
    tiers = expand_tiers(args.tier)
    episodes = None if args.episodes is None else _positive_int(args.episodes, "--episodes")
    workers = None if args.workers is None else _positive_int(args.workers, "--workers")
    if args.backend not in bench.BACKENDS:
        raise MjnavError(f"--backend must be one of {', '.join(bench.BACKENDS)}, got {args.backend!r}")
    if args.address is not None and args.backend != "ray":
        raise MjnavError("--address (a Ray cluster) needs --backend ray")
    if args.backend == "ray":  # before any agent loads: a missing extra or a dead cluster must not cost a bench
        ray_backend.import_ray()
        if args.address is not None:
            ray_backend.check_address(args.address)
    step_timeout = check_step_timeout(args.agent_step_timeout, "--agent-step-timeout")
    # Every output is checked before any episode runs: a typo must not cost a bench.
    json_path = None if args.json is None else check_output_path(args.json, "--json")
    plot_path = None if args.plot is None else bench.check_plot_path(args.plot, "--plot")
    report_dir = None if args.report is None else check_output_dir(args.report, "--report")
    if args.agents is not None and args.agents_single is not None:
        raise MjnavError("give --agent NAME or --agents A,B,..., not both")
    requested = args.agents if args.agents is not None else args.agents_single
    if requested is not None:
        agents = [a.strip() for a in requested.split(",") if a.strip()]
        if not agents:
            raise MjnavError("--agents needs at least one agent name")
        bench.check_agent_names(agents)
        for agent in agents:
            for tier in tiers:
                bench.load_agent_guarded(agent, tier, step_timeout)  # fail here, before any worker starts
    else:
        agents = []
        per_tier = [available_agents(t) for t in tiers]
        for name in SHIPPED_AGENTS:
            missing = [m[name] for _ok, m in per_tier if name in m]
            if missing:
                print(f"note: skipping {name}: {missing[0]}", file=sys.stderr)
            else:
                agents.append(name)
    n_videos = videos_requested(args)  # validates the video options and creates --video-dir
    torch.set_num_threads(1)
    warning = provenance.simulator_warning()
    if warning is not None:
        print(warning, file=sys.stderr)

    started = time.time()
    document = bench.run_bench(tiers, agents, episodes=episodes, workers=workers,
                               progress=not args.no_progress, agent_step_timeout=step_timeout,
                               backend=args.backend, address=args.address)
    document["command"] = "mjnav bench " + " ".join(_argv_of(args, document["workers"]))
    # The results file first: a standard output that fails (a full disk) must not lose it.
    # A results file that fails is reported after the tables, which still show the results.
    written = json_error = None
    if json_path is not None:
        try:
            written = _write_results(json_path, document)
        except MjnavError as e:
            json_error = e
    for tier in tiers:
        print(bench.format_table(document, tier))
        print()
    if len(tiers) > 1:
        print(bench.format_tier_success_table(document))
        print()
    if json_error is not None:
        raise json_error
    if written is not None:
        print(f"results: {written}")
    if plot_path is not None:
        print(f"plot: {bench.plot_results(document, plot_path, '--plot')}")
    video_summaries = _record_videos(args, document, tiers, agents, step_timeout) if n_videos else []
    if report_dir is not None:
        page = report_for_bench(document, report_dir, video_paths=video_summaries, progress=not args.no_progress,
                                step_timeout=step_timeout)
        print(f"report: {page}")
    print(f"mjnav bench: {len(agents)} agent(s) x {sum(d['episodes'] for d in document['tiers'].values())} "
          f"episodes in {time.time() - started:.1f} s with {document['workers']} worker(s)"
          + (" (Ray)" if args.backend == "ray" else ""))
    return 0


def _write_results(json_path, document: dict):
    """Write the JSON; if that fails after the episodes ran (a disk that filled up, a
    directory removed meanwhile), save it in the system's temporary folder instead and
    say where in the one-line error, so that no bench is lost to a write."""
    try:
        return bench.write_json_atomic(json_path, document, "--json")
    except MjnavError as e:
        rescue = None
        try:
            fd, rescue = tempfile.mkstemp(prefix="mjnav-bench-", suffix=".json")
            os.close(fd)
            bench.write_json_atomic(rescue, document, None)
        except (OSError, MjnavError):
            if rescue is not None:  # the empty file mkstemp made
                with contextlib.suppress(OSError):
                    os.unlink(rescue)
            raise MjnavError(f"{e}; the results are only in the tables printed above") from None
        raise MjnavError(f"{e}; the results were saved to {rescue} instead") from None


def _record_videos(args, document, tiers, agents, step_timeout) -> list[dict]:
    """Re-run the first --videos episodes of every agent with a recorder attached.

    Episodes are deterministic for a (tier, world seed, agent), so each video is the
    episode the bench scored; the outcome and step count are checked against the record.
    Returns the summaries (path, record) of the videos, for the HTML report.
    """
    scored = {(r["tier"], r["tier_version"], r["agent"], r["world_seed"]): r for r in document["records"]}
    summaries = []
    for tier in tiers:
        for agent in agents:
            policy = bench.load_agent_guarded(agent, tier, step_timeout)
            for summary in record_videos_for_bench(args, tier, agent, policy):
                rec = summary["record"]
                ref = scored.get((rec["tier"], rec["tier_version"], agent, rec["world_seed"]))
                same = ref is not None and (ref["outcome"], ref["steps"]) == (rec["outcome"], rec["steps"])
                note = "" if same else "  (differs from the scored episode: the agent is not deterministic)"
                print(f"video: {summary['path']} ({rec['outcome']} after {rec['steps']} steps){note}")
                summaries.append(summary)
    return summaries


def _argv_of(args, workers: int) -> list[str]:
    out = [f"--tier {args.tier}"]
    if args.agents or args.agents_single:
        out.append(f"--agents {args.agents or args.agents_single}")
    for flag in ("episodes", "json", "plot", "report"):
        if getattr(args, flag) is not None:
            out.append(f"--{flag} {getattr(args, flag)}")
    out.append(f"--workers {workers}")
    if args.backend != "process":
        out.append(f"--backend {args.backend}")
    if args.address is not None:
        out.append(f"--address {args.address}")
    if float(args.agent_step_timeout) != DEFAULT_AGENT_STEP_TIMEOUT_S:
        out.append(f"--agent-step-timeout {args.agent_step_timeout}")
    return out
