"""The evaluation report: ``eval.md`` (a markdown table), ``eval.csv`` (one row per agent), ``episodes.csv`` (one
row per agent and episode), and PNG plots of one task (``path_3d.png``: each agent's tip path against the
segment; ``deviation.png`` and ``singular_distance.png`` over time), GIFs of an episode
(:func:`animate_episode`) and MP4s of one through Gymnasium's ``RecordVideo`` (:func:`record_video`). Every
file is written atomically.

A report folder is never overwritten silently: :func:`report_folder` refuses a folder that holds a report
unless asked to replace it (``force``), and picks a fresh one (``eval-2``, ``eval-3``, ...) for the default. A report
is written under :func:`writing_report`, which marks the folder (:data:`IN_PROGRESS`) before its first file and
unmarks it after its last: a folder still marked once its writer has gone holds an *unfinished* report (the
evaluation was killed), which the next evaluation into it redoes without ``force``; one whose writer still runs is
refused.
"""

from __future__ import annotations

import csv
import io
import json
import os
import socket
import time
import warnings
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from agents.evaluation.episodes import METRICS, EpisodeRecord
from agents.support.errors import ReportExistsError
from sph4_env.files import atomic_path, atomic_write_text, fresh_folder, output_folder
from sph4_env.reward import REWARD_TERMS

__all__ = ["IN_PROGRESS", "REPORT_FILES", "animate_episode", "has_report", "plot_case", "record_video", "report_folder",
           "report_writer", "write_report", "writing_report"]

#: The documentation's home (pyproject's ``Documentation`` URL): the report points a reader there.
DOCS_URL = "https://github.com/sph4-env/sph4-env/blob/main/docs"

#: The files that make a report folder (the plots are optional).
REPORT_FILES = ("eval.md", "eval.csv", "episodes.csv")
UNITS = ("Units: mm; singular distance normalized; max_joint_step in degrees (q1, q3) or mm (q2, q4); "
         "limit_contacts and episode_length in steps per episode; singular_penalty in return units; normalized_score: 0 = "
         "random actions, 100 = the reference tracker (the section below). Definitions: "
         f"{DOCS_URL}/tasks-and-evaluation.md#the-metrics")


#: The mark of a report folder being written (:func:`writing_report`): JSON ``{"pid", "host", "started"}``.
IN_PROGRESS = ".report-in-progress"


def has_report(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` holds any file of a report."""
    return any((Path(folder) / name).exists() for name in REPORT_FILES)


def report_writer(folder: str | os.PathLike) -> dict | None:
    """The mark of the evaluation writing ``folder`` (``{"pid", "host", "started", "running"}``; ``running``: that
    process is alive on this host), or ``None`` if no evaluation is writing it or was killed while writing it."""
    mark = Path(folder) / IN_PROGRESS
    try:
        writer = json.loads(mark.read_text())
        pid, host = int(writer["pid"]), str(writer["host"])
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError):  # a mark cut short by the kill itself
        return {"pid": None, "host": None, "started": None, "running": False}
    running = host == socket.gethostname() and pid != os.getpid() and _alive(pid)
    return {"pid": pid, "host": host, "started": writer.get("started"), "running": running}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _finished_report(folder: Path) -> bool:
    """A report that an evaluation finished (or one that is being written now): what a fresh folder must not hold."""
    writer = report_writer(folder)
    return (has_report(folder) and writer is None) or bool(writer and writer["running"])


@contextmanager
def writing_report(folder: str | os.PathLike) -> Iterator[Path]:
    """Mark ``folder`` as being written (:data:`IN_PROGRESS`, first) while the block writes its report; unmark it
    after the block's last file. An exception (Ctrl-C, a kill, a full disk) leaves the mark: the report is
    unfinished, and :func:`report_folder` lets the next evaluation redo it."""
    folder = Path(folder)
    mark = folder / IN_PROGRESS
    atomic_write_text(mark, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                        "started": time.strftime("%Y-%m-%dT%H:%M:%S")}))
    yield folder
    mark.unlink(missing_ok=True)


def report_folder(out: str | os.PathLike | None, default: str | os.PathLike, *, force: bool = False) -> Path:
    """Where to write a report, checked before anything is evaluated.

    ``out`` given: that folder; if it holds a finished report, ``force`` replaces it, else
    :class:`ReportExistsError`; an unfinished one (its evaluation was killed: :func:`writing_report`) is redone, with
    a warning; one an evaluation is writing now is an error. ``out`` None: ``default`` if it holds no finished
    report (or ``force``), else the first of ``default-2``, ``default-3``, ... that holds none. Either way
    :class:`~sph4_env.files.OutputError` if the folder cannot be written (a file in its place or above it, no
    permission).
    """
    if out is not None:
        out = Path(out)
        output_folder(out)
        writer = report_writer(out)
        if writer and writer["running"]:
            raise ReportExistsError(f"{out} is being written by another evaluation (process {writer['pid']}, started "
                                    f"{writer['started']}); wait for it, or choose another --out")
        if writer is not None and has_report(out):
            warnings.warn(f"{out} holds an unfinished report (its evaluation was stopped before the end): redoing it",
                          stacklevel=3)
        elif has_report(out) and not force:
            raise ReportExistsError(f"{out} already holds a report ({', '.join(REPORT_FILES)}); pass --force to "
                                    "replace it, or choose another --out")
        return out
    fresh = Path(default) if force else fresh_folder(default, _finished_report)
    output_folder(fresh)
    if fresh != Path(default):
        warnings.warn(f"{default} already holds a report: writing this one to {fresh} (--force replaces it)",
                      stacklevel=3)
    elif report_writer(fresh) is not None and has_report(fresh):
        warnings.warn(f"{fresh} holds an unfinished report (its evaluation was stopped before the end): redoing it",
                      stacklevel=3)
    return fresh


def _fmt(value: float) -> str:
    return f"{value:.3f}" if abs(value) < 1000 else f"{value:.1f}"


def _csv_text(rows: list[list]) -> str:
    buffer = io.StringIO(newline="")
    csv.writer(buffer).writerows(rows)
    return buffer.getvalue()


def _return_terms_lines(results: Mapping[str, dict]) -> list[str]:
    """The return term by term: each term's mean over the agent's episodes of its sum over the episode."""
    lines = ["## The return, term by term", "",
             "Mean per episode of each reward term (`sph4_env.reward.REWARD_TERMS`, signed: they sum to the return).",
             "", "| agent | " + " | ".join(REWARD_TERMS) + " | return |", "|---" * (len(REWARD_TERMS) + 2) + "|"]
    for name, res in results.items():
        means = [np.mean([e.return_terms[t] for e in res["episodes"]]) for t in REWARD_TERMS]
        lines.append(f"| {name} | " + " | ".join(f"{v:.2f}" for v in means) + f" | {res['metrics']['mean_return']:.2f} |")
    return [*lines, ""]


def write_report(results: Mapping[str, dict], out: str | os.PathLike, *, title: str = "Evaluation",
                 note: str = "") -> dict[str, Path]:
    """Write ``eval.md``, ``eval.csv`` and ``episodes.csv`` into ``out``; returns their paths.

    ``results``: ``{name: {"metrics": {...}, "episodes": [EpisodeRecord]}}`` (what the episode runner returns).
    """
    out = Path(out)
    paths = {"markdown": out / "eval.md", "csv": out / "eval.csv", "episodes": out / "episodes.csv"}
    lines = [f"# {title}", ""]
    if note:
        lines += [note, ""]
    # normalized_score where every agent has one (agents.evaluation.scores adds it)
    columns = [*METRICS, *(["normalized_score"] if all("normalized_score" in r["metrics"] for r in results.values())
                           else [])]
    lines += ["| agent | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for name, res in results.items():
        lines.append(f"| {name} | " + " | ".join(_fmt(res["metrics"][m]) for m in columns) + " |")
    lines += ["", UNITS, "", *_return_terms_lines(results)]
    atomic_write_text(paths["markdown"], "\n".join(lines))
    rows = [["agent", *columns]] + [[name, *(repr(res["metrics"][m]) for m in columns)]
                                    for name, res in results.items()]
    atomic_write_text(paths["csv"], _csv_text(rows))
    keys = [k for k in EpisodeRecord.__dataclass_fields__ if k not in EpisodeRecord.TRACES]
    rows = [keys] + [[getattr(r, k) for k in keys] for res in results.values() for r in res["episodes"]]
    atomic_write_text(paths["episodes"], _csv_text(rows))
    return paths


def plot_case(records: Mapping[str, EpisodeRecord], out: str | os.PathLike, *, control_period: float,
              title: str = "") -> list[Path]:
    """PNGs of one task for several agents: 3-D tip paths with the segment, deviation and singular distance."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    written = []
    line = next(iter(records.values())).line
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*line.T, "k--", lw=2, label="segment")
    for name, r in records.items():
        ax.plot(*r.tip.T, lw=1.5, label=f"{name} ({'ok' if r.success else 'fail'})")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title(title or "tip path")
    ax.legend(loc="upper left", fontsize=8)
    written.append(save_png(fig, out / "path_3d.png"))
    for key, ylabel, fname in (("deviation", "distance from the segment [mm]", "deviation.png"),
                               ("singular_distance", "normalized singular distance", "singular_distance.png")):
        fig, ax = plt.subplots(figsize=(7, 4))
        for name, r in records.items():
            values = getattr(r, key)
            ax.plot(np.arange(1, len(values) + 1) * control_period, values, label=name)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        written.append(save_png(fig, out / fname))
    return written


def animate_episode(env, agent, task: Mapping, path: str | os.PathLike, *, seed: int | None = None,
                    stride: int = 1) -> Path:
    """A GIF of one episode of ``agent`` on ``task`` (paper units) in ``env`` (``render_mode="rgb_array"``): the
    arm, the segment and the tip's trace, every ``stride``-th step, played at the env's control rate (through
    ``imageio``, the ``plot`` extra). Written atomically; returns ``path``."""
    import imageio.v3 as iio

    obs, _ = env.reset(seed=seed, options={"q_initial": task["q_initial"], "q_goal": task["q_goal"]})
    agent.reset(env)
    frames, step, done = [env.render()], 0, False
    while not done:
        obs, _, terminated, truncated, _ = env.step(agent.act(obs, env))
        done, step = terminated or truncated, step + 1
        if step % stride == 0 or done:
            frames.append(env.render())
    duration_ms = 1000.0 * env.unwrapped.control_period * stride
    path = Path(path)
    with atomic_path(path) as tmp:
        iio.imwrite(tmp, np.stack(frames), extension=".gif", duration=duration_ms, loop=0)
    return path


def record_video(env, agent, task: Mapping, path: str | os.PathLike, *, seed: int | None = None):
    """An MP4 of one episode of ``agent`` on ``task`` (paper units) through Gymnasium's ``RecordVideo``.

    ``env`` must have ``render_mode="rgb_array"`` (either backend); the video plays at the env's control rate
    (its ``metadata["render_fps"]``). ``RecordVideo`` writes through moviepy, the ``video`` extra
    (``pip install "sph4-env[video]"``, i.e. ``gymnasium[other]``). The file is written into a fresh folder
    beside ``path`` and moved onto it, so ``path`` is never half written. Returns ``(path, EpisodeRecord)``.

    Raises:
        ValueError: ``path`` does not end in ``.mp4``.
        ImportError: moviepy is missing (the message names the extra).
    """
    import shutil
    import tempfile

    from gymnasium.wrappers import RecordVideo

    from agents.evaluation.episodes import run_episode

    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"video path {str(path)!r} must end in .mp4")
    try:
        import moviepy  # noqa: F401 -- RecordVideo imports it only when the episode ends
    except ImportError as exc:
        raise ImportError('videos need moviepy: pip install "sph4-env[video]" (gymnasium[other])',
                          name="moviepy") from exc
    path.parent.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix=f".{path.stem}-", dir=path.parent))
    try:
        videos = folder / "videos"  # created by RecordVideo (an existing folder makes it warn)
        recorder = RecordVideo(env, str(videos), episode_trigger=lambda episode: episode == 0, name_prefix="episode",
                               disable_logger=True)
        record = run_episode(recorder, agent, task, seed=seed)
        if recorder.recording:
            recorder.stop_recording()
        (video,) = videos.glob("*.mp4")
        os.replace(video, path)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return path, record


def save_png(fig, path: str | os.PathLike, dpi: int = 100) -> Path:
    """Write a matplotlib figure as a PNG atomically and close it; returns the path."""
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path
