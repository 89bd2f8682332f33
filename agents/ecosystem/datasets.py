"""Offline-RL datasets of the classical trackers, in Minari's format (``minari.load_dataset`` reads them).

:func:`write_expert_dataset` runs a tracker of :mod:`agents.trackers` (``paper_ik``, ``clik``, any name of
:data:`~agents.trackers.TRACKERS`) through :class:`~agents.trackers.EnvTracker` on
``gymnasium.make("Sph4StraightPath-v0", observation_mode=...)`` wrapped in Minari's own ``DataCollector``, and
writes the episodes with ``DataCollector.create_dataset`` (Minari 0.5's API)::

    from agents.ecosystem.datasets import write_expert_dataset

    dataset = write_expert_dataset("sph4/paper_ik-v0", expert="paper_ik", n_episodes=100)
    dataset = write_expert_dataset("sph4/clik-goal-v0", expert="clik", observation_mode="goal")

    import minari
    minari.load_dataset("sph4/paper_ik-v0").total_episodes     # 100

What is stored:

* the episodes: observations (the 24-vector, or goal mode's ``Dict``), the actions the tracker took (float32, the
  action space's dtype: the env stepped on exactly these), rewards, terminations, truncations; with
  ``record_infos`` the step infos too (``is_success``, ``deviation_mm``, ``reward_terms``, ...);
* each episode's reset seed: episode ``i`` is reset with ``seed + i`` (the task it tracks is drawn from that
  seed), so ``env.reset(seed=seed + i)`` on the dataset's env reproduces it;
* the env spec, ID ``Sph4StraightPath-v0`` (versioned) with the keywords the env was made with, also as the
  evaluation env (``dataset.recover_environment()``);
* ``ref_max_score``: the reference tracker's mean return on the dataset's episodes (``paper_ik_optimal`` on the
  analytic backend, the better of ``paper_ik`` and ``paper_ik_servo`` on MuJoCo); ``ref_min_score``: uniformly random
  actions' (:class:`agents.evaluation.scores.RandomAgent`) on the same reset seeds: the reports' normalized-score
  scale (:func:`score_scale`). ``minari.get_normalized_score(dataset, returns)`` maps these to 1 and 0. Minari's own ``expert_policy`` route
  is not used: it calls a policy on observations alone, and a tracker needs the task the env was reset with;
* ``algorithm_name`` (the tracker and its options), ``author``, ``code_permalink`` (the project's source),
  ``requirements`` (``sph4-env>=`` this version) and a description.

Where: Minari's datasets folder, ``$MINARI_DATASETS_PATH`` or ``~/.minari/datasets``; ``data_path`` puts one
dataset elsewhere (:func:`minari_datasets_path` sets the variable for the ``minari`` calls that read it back).
The command line is :mod:`agents.commands.dataset` (``sph4-dataset``). Minari is the ``minari`` extra
(``pip install "sph4-env[minari]"``: ``minari[create,hdf5]``, whose ``create`` pulls jax for the collector).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from agents.support.errors import ConfigError, Interrupted, InterruptWatch, OutputError
from agents.support.progress import Progress
from sph4_env.files import DISK_ERRNOS, output_folder

if TYPE_CHECKING:  # the minari extra
    import minari

__all__ = ["AUTHOR", "CODE_PERMALINK", "OBSERVATION_MODES", "collect_episode", "minari_datasets_path",
           "score_scale", "write_expert_dataset"]

#: The project's source (pyproject's ``[project.urls] Source``; tests/test_ecosystem.py checks they agree).
CODE_PERMALINK = "https://github.com/sph4-env/sph4-env"
#: pyproject's ``authors``.
AUTHOR = "The sph4-env developers"
#: Where to reach them (Minari asks for an e-mail "or some other obvious contact information").
CONTACT = "https://github.com/sph4-env/sph4-env/issues"
OBSERVATION_MODES = ("vector", "goal")
#: The folder, inside the datasets folder, where each collection keeps Minari's working files (``<pid>-<host>/``):
#: Minari's ``DataCollector`` makes a ``tmp*`` folder in the datasets folder and removes it only on ``close()``, so a
#: killed collection would leave it beside the datasets for good. Here a collection's working folder is its own,
#: and a later collection removes the ones whose process is gone.
STAGING = ".sph4-collecting"


def _minari():
    try:
        import minari
    except ImportError as exc:
        raise ImportError('the datasets need Minari: pip install "sph4-env[minari]"', name="minari") from exc
    return minari


@contextmanager
def minari_datasets_path(path: str | os.PathLike | None) -> Iterator[Path]:
    """Within the block, Minari's datasets folder is ``path`` (``MINARI_DATASETS_PATH``, which every ``minari``
    call reads when it runs); ``None`` leaves it as it is. The variable is restored afterwards. Yields the folder."""
    if path is None:
        current = os.environ.get("MINARI_DATASETS_PATH")
        yield Path(current) if current else Path.home() / ".minari" / "datasets"
        return
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(path).resolve())
    try:
        yield Path(path).resolve()
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


@contextmanager
def staging_folder(root: Path) -> Iterator[Path]:
    """A working folder of this process under ``root / STAGING`` for Minari's collector (removed afterwards, however
    the block ends); first, the folders of collections on this host whose process has gone (killed) are removed."""
    staging = root / STAGING
    host = socket.gethostname()
    for folder in staging.glob("*") if staging.is_dir() else []:
        pid, _, folder_host = folder.name.partition("-")
        if folder_host == host and pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(folder, ignore_errors=True)
    mine = staging / f"{os.getpid()}-{host}"
    mine.mkdir(parents=True, exist_ok=True)
    (mine / "owner.json").write_text(json.dumps({"pid": os.getpid(), "host": host}))
    try:
        yield mine
    finally:
        shutil.rmtree(mine, ignore_errors=True)
        try:
            staging.rmdir()  # only if no other collection is using it
        except OSError:
            pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _refused_write(err: BaseException) -> int | None:
    """The errno of a write the file system refused (:data:`~sph4_env.files.DISK_ERRNOS`), else ``None``.

    Minari's collector writes through h5py, whose HDF5 errors are a ``RuntimeError`` carrying the errno only in
    its text (``"... errno = 28, error message = 'No space left on device' ..."``), and an ``OSError`` without a
    file name: both are read here so that a full disk is one line naming the dataset, not HDF5's traceback.
    """
    if isinstance(err, OSError) and err.errno in DISK_ERRNOS:
        return err.errno
    found = re.search(r"errno = (\d+)", str(err)) if isinstance(err, RuntimeError | OSError) else None
    if found and int(found.group(1)) in DISK_ERRNOS:
        return int(found.group(1))
    return None


def _write_failed(dataset_id: str, root: Path, err: BaseException, replaced: bool) -> OutputError:
    number = _refused_write(err)
    return OutputError(f"cannot write the dataset {dataset_id} in {root}: {os.strerror(number)} (errno {number})"
                       f"{'; the dataset it replaced was already deleted' if replaced else ''}: free some space or "
                       "choose another --data-path, then run it again")


def collect_episode(env: gym.Env, tracker, seed: int) -> tuple[float, int]:
    """One episode of ``tracker`` (an :class:`~agents.trackers.EnvTracker`) on ``env`` reset with ``seed``; the
    actions are cast to the action space's dtype before the step (what the env and a collector see).

    Returns:
        The episode's return and its length.
    """
    obs, _ = env.reset(seed=seed)
    tracker.reset(env)
    dtype = env.action_space.dtype
    total, steps, done = 0.0, 0, False
    while not done:
        action = np.asarray(tracker.act(obs, env), dtype=dtype)
        obs, reward, terminated, truncated, _ = env.step(action)
        total, steps, done = total + float(reward), steps + 1, terminated or truncated
    return total, steps


def score_scale(env: gym.Env, seeds: list[int], expert: str, expert_returns: list[float],
                on_episode: Callable[[], object] | None = None) -> dict:
    """The dataset's reference scores on the episodes reset with ``seeds``, the scale of the project's reports
    (:mod:`agents.evaluation.scores`): ``ref_min_score``, the mean return of uniformly random actions
    (:class:`~agents.evaluation.scores.RandomAgent`, episode ``k`` seeded with ``[0, k]``); ``ref_max_score``, the
    reference tracker's (``paper_ik_optimal`` on the analytic backend, the best of
    :data:`~agents.evaluation.scores.MUJOCO_REFERENCES` on MuJoCo). The expert's own ``expert_returns`` stand in for
    its episodes where it is a reference. ``on_episode`` is called after each episode run (a progress bar's update).

    Returns:
        ``{"ref_min_score", "ref_max_score", "reference"}`` (the reference tracker's name).
    """
    from agents.evaluation.scores import RandomAgent, reference_agents
    from agents.trackers import EnvTracker

    def mean_return(agent) -> float:
        returns = []
        for s in seeds:
            returns.append(collect_episode(env, agent, s)[0])
            if on_episode is not None:
                on_episode()
        return float(np.mean(returns))

    ref_min = mean_return(RandomAgent())
    candidates = {name: float(np.mean(expert_returns)) if name == expert else mean_return(EnvTracker(name))
                  for name in reference_agents(env.unwrapped.params.backend)}
    best = max(candidates, key=candidates.get)
    return {"ref_min_score": ref_min, "ref_max_score": candidates[best], "reference": best}


def write_expert_dataset(dataset_id: str, expert: str = "paper_ik", n_episodes: int = 100,
                         observation_mode: str = "vector", seed: int = 0, *,
                         data_path: str | os.PathLike | None = None, env_kwargs: Mapping[str, Any] | None = None,
                         expert_options: Mapping[str, Any] | None = None, record_infos: bool = True,
                         description: str | None = None, overwrite: bool = False,
                         data_format: str | None = None, progress: bool | IO[str] = False) -> minari.MinariDataset:
    """Collect ``n_episodes`` of the tracker ``expert`` with Minari's ``DataCollector`` and write them as the Minari
    dataset ``dataset_id`` (what is stored: the module docstring).

    Args:
        dataset_id: Minari's ``(namespace/)name-vN``, e.g. ``"sph4/paper_ik-v0"``, ``"sph4/clik-goal-v0"``.
        expert: A tracker's name (:data:`~agents.trackers.TRACKERS`): ``"paper_ik"``, ``"clik"``, ...
        n_episodes: Episodes to collect (>= 1); episode ``i`` is reset with ``seed + i``.
        observation_mode: ``"vector"`` (the 24-vector) or ``"goal"`` (the ``Dict`` of HER).
        seed: The first episode's reset seed, and the random reference policy's action seed.
        data_path: Minari's datasets folder for this dataset (default ``$MINARI_DATASETS_PATH`` or
            ``~/.minari/datasets``).
        env_kwargs: More keywords of ``gymnasium.make("Sph4StraightPath-v0", ...)`` (``backend``,
            ``reward_weights``, ``max_episode_steps``, ...); stored in the dataset's env spec.
        expert_options: The tracker's options (:func:`~agents.trackers.make_tracker`), e.g. ``clik``'s
            ``reference="projection"``.
        record_infos: Store the step infos too.
        description: The dataset's description (default: one naming the expert, the mode and the seeds).
        overwrite: Replace a dataset of that ID in the folder (else that is an error).
        data_format: Minari's storage format (``"hdf5"``, the default, or ``"arrow"`` with pyarrow).
        progress: Show the episodes collected with rate and ETA, on stdout (``True``) or a stream.

    Returns:
        The written dataset (``minari.MinariDataset``).

    Raises:
        ConfigError: an unknown expert, expert option, env keyword or observation mode, ``n_episodes < 1``, a
            malformed dataset ID (no ``-vN``), or an ``observation_mode`` in ``env_kwargs`` too.
        OutputError: the dataset exists and ``overwrite`` is false; ``data_path`` is a file, under one, or not writable.
        Interrupted: Ctrl-C (nothing written; a dataset replaced with ``overwrite`` is still there).
        ImportError: Minari is not installed (the message names the extra).
    """
    from agents.evaluation.scores import reference_agents
    from agents.trackers import TRACKERS, EnvTracker
    from sph4_env import ENV_ID, __version__

    if expert not in TRACKERS:
        raise ConfigError(f"expert = {expert!r} is not a tracker; the trackers are: {', '.join(TRACKERS)}")
    if observation_mode not in OBSERVATION_MODES:
        raise ConfigError(f"observation_mode = {observation_mode!r} is not one of {list(OBSERVATION_MODES)}")
    if int(n_episodes) != n_episodes or n_episodes < 1:
        raise ConfigError(f"n_episodes = {n_episodes!r} must be an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed = {seed!r} must be an integer >= 0 (episode i is reset with seed + i)")
    if data_path is not None:
        output_folder(data_path, flag="--data-path")  # a file in the way, or above it, or a folder not writable
    env_kwargs = dict(env_kwargs or {})
    if "observation_mode" in env_kwargs:
        raise ConfigError("observation_mode is write_expert_dataset's own argument, not one of env_kwargs")
    minari = _minari()
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        ok = parse_dataset_id(dataset_id)[2] is not None
    except (ValueError, TypeError):  # Minari 0.5.4 raises TypeError for an ID without a version
        ok = False
    if not ok:
        raise ConfigError(f"dataset ID {dataset_id!r} is not Minari's (namespace/)name-vN, e.g. sph4/paper_ik-v0")
    try:
        tracker = EnvTracker(expert, **dict(expert_options or {}))  # a bad option fails here
    except (TypeError, ValueError) as err:
        raise ConfigError(f"expert_options {dict(expert_options or {})} of {expert}: {err}") from None
    seeds = [int(seed) + i for i in range(int(n_episodes))]
    options = ", ".join(f"{k}={v!r}" for k, v in sorted((expert_options or {}).items()))
    algorithm = f"{expert}({options})" if options else expert

    with minari_datasets_path(data_path) as root:
        if (root / dataset_id).exists() and not overwrite:
            raise OutputError(f"a Minari dataset {dataset_id} exists in {root}: pass overwrite=True "
                              "(sph4-dataset --force) to replace it, or bump its version (-vN)")
        try:
            made = gym.make(ENV_ID, observation_mode=observation_mode, **env_kwargs)
        except (TypeError, ValueError) as err:  # an unknown keyword, a value out of range
            raise ConfigError(f"env_kwargs {env_kwargs}: {err}") from None
        with staging_folder(root) as staging:
            with minari_datasets_path(staging):  # Minari's working files: this collection's own folder
                env = minari.DataCollector(made, record_infos=record_infos, data_format=data_format)
            returns = []
            try:
                with (InterruptWatch() as watch,
                      Progress(f"dataset {dataset_id}: {expert}", len(seeds), "episodes", enabled=bool(progress),
                               stream=None if progress is True or not progress else progress) as shown):
                    for s in seeds:
                        returns.append(collect_episode(env, tracker, s)[0])
                        shown.update(1)
                        watch.check()
                reference = gym.make(ENV_ID, observation_mode=observation_mode, **env_kwargs)
                runs = 1 + sum(name != expert for name in reference_agents(reference.unwrapped.params.backend))
                try:
                    with Progress(f"dataset {dataset_id}: reference scores", runs * len(seeds), "episodes",
                                  enabled=bool(progress),
                                  stream=None if progress is True or not progress else progress) as shown:
                        scale = score_scale(reference, seeds, expert, returns,
                                            on_episode=lambda: shown.update(1))
                finally:
                    reference.close()
                replaced = (root / dataset_id).exists()
                if replaced:  # overwrite: the old dataset goes once the new one is collected
                    minari.delete_dataset(dataset_id)
                text = description or (
                    f"{n_episodes} episodes of the classical tracker {algorithm} (agents.trackers) on {ENV_ID} "
                    f"({observation_mode} observations), reset with seeds {seeds[0]}..{seeds[-1]} (episode i: seed "
                    f"{seeds[0]} + i); its mean return {np.mean(returns):.2f}. ref_max_score: the reference tracker "
                    f"{scale['reference']}'s mean return on the same tasks; ref_min_score: uniformly random actions' "
                    f"(agents.evaluation.scores: the reports' normalized score is 100x Minari's). Written by "
                    f"agents.ecosystem.datasets.write_expert_dataset, sph4-env {__version__}.")
                try:
                    return env.create_dataset(
                        dataset_id=dataset_id, eval_env=made.spec, algorithm_name=algorithm, author=AUTHOR,
                        author_email=CONTACT, code_permalink=CODE_PERMALINK, ref_min_score=scale["ref_min_score"],
                        ref_max_score=scale["ref_max_score"], num_episodes_average_score=len(seeds),
                        description=text, requirements=[f"sph4-env>={__version__}"])
                except (OSError, RuntimeError) as err:
                    if _refused_write(err) is None:
                        raise
                    shutil.rmtree(root / dataset_id, ignore_errors=True)  # a part-written dataset is no dataset
                    raise _write_failed(dataset_id, root, err, replaced) from None
            except (OSError, RuntimeError) as err:  # while collecting: Minari's files in the working folder
                if _refused_write(err) is None:
                    raise
                raise _write_failed(dataset_id, root, err, False) from None
            except KeyboardInterrupt:
                kept = "the dataset that was there is kept" if (root / dataset_id).exists() else "nothing was written"
                raise Interrupted(f"{len(returns)} of {len(seeds)} episodes collected and dropped (Minari writes a "
                                  f"dataset at the end), {kept}; run the same command again") from None
            finally:
                env.close()
