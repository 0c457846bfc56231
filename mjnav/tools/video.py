"""MP4 video of an mjnav episode, streamed frame by frame through imageio-ffmpeg.

:class:`EpisodeVideo` hooks into ``run_episode`` (its ``on_step``), renders each
step with :class:`mjnav.tools.scene.EpisodeRenderer` and encodes it at once, so a
500-step episode never sits in memory. The file is written beside its final name
as ``.<name>.<random>.partial.mp4`` and renamed over it only when complete: an
interrupted run leaves no half-written video under the requested name.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional

import imageio_ffmpeg
from tqdm import tqdm

import mjnav.supervisor as supervisor
from mjnav.errors import MjnavError
from mjnav.eval.rollout import DEFAULT_AGENT_STEP_TIMEOUT_S, run_episode
from mjnav.io import check_output_path, default_file_mode
from mjnav.tools.scene import DEFAULT_HEIGHT, DEFAULT_WIDTH, EpisodeRenderer, check_frame_size, check_view

MIN_FPS, MAX_FPS = 0.1, 240.0
"""Video frame rates accepted (ffmpeg's H.264 encoder fails outside a sane range)."""
def _check_complete_mp4(path) -> None:
    """OSError unless ``path`` is an MP4 that ffmpeg finished: flushed to the disk and
    holding its index (the ``moov`` box, written last; an encoder that met a full disk
    leaves a file without it, and may still exit as if it succeeded)."""
    with open(path, "rb+") as f:
        os.fsync(f.fileno())
        data = f.read()
    if b"moov" not in data:
        raise OSError(28, "the encoder did not finish the file (no MP4 index; is the disk full?)")


HOLD_LAST_S = 1.0
"""The last frame is held this long so the outcome can be read."""


def check_video_path(out_path, flag: str = "video output") -> Path:
    """Return ``out_path`` as a Path if an MP4 can be written there, else raise MjnavError
    (see :func:`mjnav.io.check_output_path`; ``flag`` names it in the message)."""
    return check_output_path(out_path, flag, suffixes=("mp4",))


class EpisodeVideo:
    """Streams one episode to an MP4 file, frame by frame.

    Pass :meth:`on_step` as ``run_episode``'s ``on_step`` hook, then call
    :meth:`close` for the summary; on an error call :meth:`abort` (the context
    manager form does both). The video goes to a temporary file beside
    ``out_path`` and replaces ``out_path`` only when complete. The output path,
    view, size and fps are checked here, before anything runs; the GL context
    opens on the first frame.

    Args:
      out_path: the ``.mp4`` to write; its directory must exist.
      view: ``chase``, ``top`` or ``both`` (side by side).
      width, height: size of one view in pixels (even).
      fps: frames per second; by default one frame per control step (1 / control_dt).
      agent_name: shown in the caption.
      progress: show a tqdm progress bar.
    """

    def __init__(self, out_path, view: str = "both", width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
                 fps: Optional[float] = None, agent_name: str = "", progress: bool = True):
        self.path = check_video_path(out_path)
        self.view = check_view(view)
        self.width, self.height = check_frame_size(width, height)
        if fps is not None:
            if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
                raise MjnavError(f"fps must be a positive number, got {fps!r}")
            if not MIN_FPS <= fps <= MAX_FPS:  # the encoder refuses rates outside this range
                raise MjnavError(f"fps must be between {MIN_FPS:g} and {MAX_FPS:g}, got {fps!r}")
        self.fps = fps
        self.agent_name = agent_name
        self.progress = progress
        self.frames = 0
        self._renderer: Optional[EpisodeRenderer] = None
        self._writer = None
        self._tmp: Optional[Path] = None
        self._bar = None
        self._last = None
        self._started = None
        self._outcome = None
        self._steps = 0
        self._summary: Optional[dict] = None

    def on_step(self, env, timestep) -> None:
        """Render and encode one frame (``run_episode``'s ``on_step`` hook)."""
        if self._renderer is None:
            self._open(env)
        frame = self._renderer.frame(timestep, self.agent_name)
        self._send(frame)
        self._last = frame
        self.frames += 1
        self._outcome, self._steps = env.task.outcome, env.task.step_count
        if self._bar is not None:
            self._bar.update(1)

    def close(self) -> dict:
        """Finish the file and return a summary: ``path``; ``frames`` rendered (one per
        control step plus the reset) and ``video_frames`` in the file (the last frame is
        held for :data:`HOLD_LAST_S`); ``fps``; frame ``width`` and ``height``; ``view``;
        ``outcome`` and ``steps``; ``seconds`` of wall clock from the first frame and
        ``render_fps``, frames rendered per wall-clock second (simulation, rendering and
        encoding together); the GL ``backend``."""
        if self._summary is not None:
            return self._summary
        if self._renderer is None or self._writer is None:
            raise MjnavError(f"no video to finish for {str(self.path)!r}: no frames were rendered, "
                             "or the recording was aborted")
        try:
            held = int(round(HOLD_LAST_S * self.fps))
            for _ in range(held):
                self._send(self._last)
            try:
                self._writer.close()
                self._writer = None
                _check_complete_mp4(self._tmp)
                try:
                    os.chmod(self._tmp, default_file_mode())  # mkstemp made it 0600
                except OSError:  # a file system without Unix permissions
                    pass
                os.replace(self._tmp, self.path)
            except (OSError, RuntimeError) as e:
                raise self._write_error(e) from None
            supervisor.temp_file(self._tmp, open_=False)
            self._tmp = None
        finally:
            self._cleanup()
        elapsed = time.perf_counter() - self._started
        width, height = self._frame_size
        self._summary = {
            "path": str(self.path), "frames": self.frames, "video_frames": self.frames + held,
            "fps": self.fps, "width": width, "height": height, "view": self.view,
            "outcome": self._outcome, "steps": self._steps, "seconds": elapsed,
            "render_fps": self.frames / elapsed if elapsed > 0 else float("nan"), "backend": self._backend}
        return self._summary

    def _send(self, frame) -> None:
        try:
            self._writer.send(frame)
        except (OSError, RuntimeError) as e:  # ffmpeg exited: a full disk, or it was killed
            raise self._write_error(e) from None

    def _write_error(self, error: BaseException) -> MjnavError:
        reason = (getattr(error, "strerror", None) or str(error).strip().split("\n")[0]
                  or type(error).__name__)
        return MjnavError(f"cannot write video {str(self.path)!r}: {reason}")

    def abort(self) -> None:
        """Drop the partial file and free the renderer."""
        self._cleanup()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.abort()

    def _open(self, env) -> None:
        spec = env.task.spec
        if self.fps is None:
            self.fps = 1.0 / spec.control_dt
        self._started = time.perf_counter()
        self._renderer = EpisodeRenderer(env, self.view, self.width, self.height)
        self._backend = self._renderer.backend
        self._frame_size = self._renderer.frame_size
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.stem}.", suffix=".partial.mp4", dir=self.path.parent)
            os.close(fd)
        except OSError as e:
            self._cleanup()
            raise MjnavError(f"cannot write in {str(self.path.parent)!r}: {e.strerror or e}") from e
        self._tmp = Path(tmp)
        supervisor.temp_file(self._tmp)  # removed by the supervisor if this process dies
        # macro_block_size=2: frame sizes are even, so ffmpeg keeps them as they are (16 would resize).
        self._writer = imageio_ffmpeg.write_frames(
            str(self._tmp), self._frame_size, fps=float(self.fps), codec="libx264", quality=7,
            macro_block_size=2, ffmpeg_log_level="error", output_params=["-preset", "veryfast"])
        self._writer.send(None)  # starts the ffmpeg process
        if self.progress:
            self._bar = tqdm(total=spec.max_steps + 1, unit="frame", desc=self.path.name, leave=False)

    def _cleanup(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:  # ffmpeg may already be gone; the partial file is dropped anyway
                pass
            self._writer = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            supervisor.temp_file(self._tmp, open_=False)
            self._tmp = None
        if self._renderer is not None:
            self._renderer.close()


def record_episode_video(env, policy: Callable, out_path, view: str = "both", width: int = DEFAULT_WIDTH,
                         height: int = DEFAULT_HEIGHT, fps: Optional[float] = None, agent_name: str = "policy",
                         progress: bool = True,
                         step_timeout: Optional[float] = DEFAULT_AGENT_STEP_TIMEOUT_S) -> dict:
    """Run one episode of ``policy`` in ``env`` (through ``run_episode``) and write it as an MP4.

    ``width`` and ``height`` are the size of one view; ``view="both"`` gives frames
    ``2 * width`` wide. Returns :meth:`EpisodeVideo.close`'s summary plus ``record``,
    the episode's ``EpisodeRecord`` as a dict. Raises MjnavError for a bad output
    path, view or size, when no offscreen GL backend is available, or when the agent
    fails or takes longer than ``step_timeout`` seconds on one step (see ``run_episode``).
    """
    video = EpisodeVideo(out_path, view, width, height, fps, agent_name, progress)
    with video:
        record = run_episode(env, policy, agent_name, on_step=video.on_step, step_timeout=step_timeout)
    summary = video.close()
    summary["record"] = record.to_dict()
    return summary
