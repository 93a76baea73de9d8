"""rlforge.ray on a two-node local Ray cluster that talks over loopback only.

The session fixture moves this test process into a private network namespace that has
only a loopback interface (Ray binds to the machine's interface even when told
127.0.0.1; in the namespace there is none to bind to), starts a head node and a second
node (``ray start``, one CPU each, dashboard and usage stats off) and stops them at the
end; a watchdog stops them after ``WATCHDOG_S`` seconds whatever happens. Needs root (for
the namespace), as CI has; elsewhere the tests are skipped with that reason.
"""

from __future__ import annotations

import ctypes
import json
import os
import pathlib
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import tomllib
from typing import Any, Dict, Iterator, List

import numpy as np
import pytest

ray = pytest.importorskip("ray")
from ray import tune  # noqa: E402

import rlforge  # noqa: E402
import rlforge.ray  # noqa: E402

CLONE_NEWNET = 0x40000000
WATCHDOG_S = 900
RAY_BIN = str(pathlib.Path(sys.executable).parent / "ray")


def _enter_private_network() -> None:
    """This process (and its children) into a new network namespace, loopback up."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.unshare(CLONE_NEWNET) != 0:
        err = ctypes.get_errno()
        pytest.skip(f"no private network namespace (unshare: {os.strerror(err)}; needs root)")
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True, timeout=10)
    names = sorted(name for _, name in socket.if_nameindex())
    assert names == ["lo"], f"interfaces in the namespace: {names}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """The address of a two-node cluster on 127.0.0.1 (see the module docs)."""
    if not os.path.exists(RAY_BIN):
        pytest.skip(f"no ray command beside {sys.executable}")
    _enter_private_network()
    tmp = tempfile.mkdtemp(prefix="rlf-ray-", dir="/tmp")  # short: Ray's socket paths
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", RAY_DEDUP_LOGS="0")
    port = _free_port()
    address = f"127.0.0.1:{port}"
    common = ["--num-cpus=1", "--node-ip-address=127.0.0.1", "--object-store-memory=200000000",
              "--disable-usage-stats"]
    stop = [RAY_BIN, "stop", "--force"]
    watchdog = subprocess.Popen(
        ["sh", "-c", f"sleep {WATCHDOG_S}; exec {' '.join(stop)}"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    try:
        subprocess.run(
            [RAY_BIN, "start", "--head", f"--port={port}", "--include-dashboard=false",
             f"--temp-dir={tmp}", *common],
            env=env, check=True, capture_output=True, timeout=120,
        )
        subprocess.run(
            [RAY_BIN, "start", f"--address={address}", *common],
            env=env, check=True, capture_output=True, timeout=120,
        )
        os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
        ray.init(address=address, log_to_driver=False)
        deadline = time.time() + 60
        while len([n for n in ray.nodes() if n["Alive"]]) < 2 and time.time() < deadline:
            time.sleep(0.5)
        assert len([n for n in ray.nodes() if n["Alive"]]) == 2
        yield address
    finally:
        if ray.is_initialized():
            ray.shutdown()
        subprocess.run(stop, env=env, capture_output=True, timeout=120)
        watchdog.kill()
        shutil.rmtree(tmp, ignore_errors=True)


def _tuner(trainable: Any, space: Dict[str, Any], path: pathlib.Path, name: str,
           **tune_config: Any) -> Any:
    return tune.Tuner(
        trainable,
        param_space=space,
        tune_config=tune.TuneConfig(metric="eval_mean", mode="max", time_budget_s=600,
                                    **tune_config),
        run_config=tune.RunConfig(
            name=name,
            storage_path=str(path),
            verbose=0,
            failure_config=tune.FailureConfig(max_failures=1),
        ),
    )


def test_a_four_trial_sweep_completes_and_picks_the_best(cluster: str, tmp_path: Any) -> None:
    train = rlforge.ray.trainable("ppo", "CartPole-v1", total_timesteps=20_000,
                                  iteration_steps=10_000, eval_episodes=5)
    space = {"learning_rate": tune.grid_search([1e-6, 3e-4, 1e-3, 3e-3]), "seed": 1}
    results = _tuner(train, space, tmp_path, "sweep").fit()
    assert len(results) == 4
    assert not results.errors
    means = {r.config["learning_rate"]: r.metrics["eval_mean"] for r in results}
    best = results.get_best_result()
    assert best.metrics["eval_mean"] == max(means.values())
    assert means[1e-6] < best.metrics["eval_mean"], means  # a rate that cannot learn loses
    # The best trial's checkpoint is the model it evaluated: the same evaluation again.
    model = rlforge.ray.load_checkpoint(best.checkpoint)
    assert isinstance(model, rlforge.PPO) and model.num_timesteps >= 20_000
    mean, _ = rlforge.evaluate_policy(model, "CartPole-v1", n_eval_episodes=5, seed=10_000)
    assert mean == best.metrics["eval_mean"]


def _killed_once(inner: Any, marker: str, after: int) -> Any:
    """`inner`, whose first attempt dies (the process exits) after its `after`-th report."""

    def flaky(config: Dict[str, Any]) -> None:
        from ray import tune as t

        report = t.report
        count = [0]

        def counting(metrics: Dict[str, Any], **kwargs: Any) -> None:
            report(metrics, **kwargs)
            count[0] += 1
            if count[0] == after and not os.path.exists(marker):
                pathlib.Path(marker).write_text("killed")
                os._exit(1)

        t.report = counting
        try:
            inner(config)
        finally:
            t.report = report

    return flaky


def _final_params(result: Any) -> np.ndarray:
    return rlforge.ray.load_checkpoint(result.checkpoint).parameters()


def test_a_killed_trial_resumes_from_its_checkpoint_bit_identically(
    cluster: str, tmp_path: Any
) -> None:
    inner = rlforge.ray.trainable("a2c", "CartPole-v1", total_timesteps=12_000,
                                  iteration_steps=4_000, eval_episodes=3)
    space = {"seed": 5}
    plain = _tuner(inner, space, tmp_path, "plain").fit()
    marker = str(tmp_path / "killed")
    flaky = _tuner(_killed_once(inner, marker, after=2), space, tmp_path, "killed").fit()
    assert os.path.exists(marker), "the first attempt was killed"
    assert not plain.errors and not flaky.errors
    a, b = plain[0], flaky[0]
    assert a.metrics["iteration"] == b.metrics["iteration"] == 3
    assert a.metrics["timesteps"] == b.metrics["timesteps"]
    np.testing.assert_array_equal(_final_params(a), _final_params(b))
    assert a.metrics["eval_mean"] == b.metrics["eval_mean"]
    # Every iteration's evaluation is the same (the killed run's third is after the restore).
    ev = lambda r: list(r.metrics_dataframe.drop_duplicates("iteration")["eval_mean"])  # noqa: E731
    assert ev(a) == ev(b)


def test_pbt_restores_checkpoints_with_mutated_learning_rates(cluster: str, tmp_path: Any) -> None:
    from ray.tune.schedulers import PopulationBasedTraining

    train = rlforge.ray.trainable("ppo", "CartPole-v1", total_timesteps=12_000,
                                  iteration_steps=3_000, eval_episodes=3)
    pbt = PopulationBasedTraining(
        time_attr="training_iteration",
        perturbation_interval=1,
        hyperparam_mutations={"learning_rate": [1e-4, 3e-4, 1e-3, 3e-3]},
        quantile_fraction=0.5,
    )
    space = {"learning_rate": tune.grid_search([1e-4, 3e-3]), "seed": 0}
    results = _tuner(train, space, tmp_path, "pbt", scheduler=pbt).fit()
    assert len(results) == 2 and not results.errors
    changed: List[bool] = []
    for r in results:
        rates = set(r.metrics_dataframe["learning_rate"])
        changed.append(len(rates) > 1)
        model = rlforge.ray.load_checkpoint(r.checkpoint)
        assert model.num_timesteps >= 12_000
        # The model's own config carries the trial's last rate.
        assert tomllib.loads(model.config())["learning_rate"] == r.config["learning_rate"]
    assert any(changed), "PBT changed some trial's learning rate"


def test_readmes_tune_snippet_runs_as_written(
    cluster: str, tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import re

    readme = pathlib.Path(__file__).resolve().parents[2] / "README.md"
    blocks = [b for b in re.findall(r"```python\n(.*?)```", readme.read_text(), flags=re.S)
              if "rlforge.ray" in b]
    assert len(blocks) == 1
    # Tune's default storage (~/ray_results, read when Ray is imported) into tmp_path.
    import ray.train.constants as constants
    import ray.tune.experiment.experiment as experiment

    for module in (constants, experiment):
        monkeypatch.setattr(module, "DEFAULT_STORAGE_PATH", str(tmp_path))
    scope: Dict[str, Any] = {}
    exec(compile(blocks[0], "README.md Ray block", "exec"), scope)
    assert isinstance(scope["model"], rlforge.PPO)
    assert scope["model"].num_timesteps >= 50_000
    assert scope["best"].metrics["eval_mean"] >= 400.0
