"""Campaigns on Dask distributed: the same results as one process, whatever the workers;
a worker killed mid-campaign loses no run; a checkpoint survives the client."""

from __future__ import annotations

import dataclasses
import functools
import os
import threading

import numpy as np
import pytest
from helpers import DASK_INSTALL, require

from twr_symbolic import cli, layout, runtime
from twr_symbolic.runtime import artefacts, cloop
from twr_symbolic.studies import campaign, robustness, scenarios
from twr_symbolic.studies.robustness import study

require("distributed", DASK_INSTALL)  # a dev dependency: in CI its absence is a failure


@pytest.fixture(scope="module")
def session():
    """(engine, client): a LocalCluster of 2 worker processes, kept for the module's
    campaigns (every engine of 2 local workers uses it)."""
    dask = campaign.Dask(workers=2, block=8)
    with campaign.session(dask) as client:
        yield dask, client


@pytest.fixture
def engine(session):
    return session[0]


def _final_psi(trajectory) -> tuple[float, int]:
    """What a test keeps of a run: its last tilt and its length."""
    return float(trajectory.x[-1, layout.STATE.index("psi")]), len(trajectory.v)


def _campaign(n: int, duration: float = 4.0):
    """n runs of the balance from 0.2 rad, each a robot with its mass scaled (seeded)."""
    robot = artefacts.robot()
    h = layout.DEFAULT_SAMPLE_PERIOD
    steps = round(duration / h)
    x0 = np.zeros(6)
    x0[layout.STATE.index("psi")] = 0.2
    common = (x0, np.zeros((steps, 5)), np.zeros((steps, 3)))
    scale = np.random.default_rng(7).uniform(0.8, 1.2, n)
    gains = runtime.controller_gains("backstepping")
    settings = runtime.LoopSettings(controller="backstepping")
    items = [(settings, artefacts.parameter_vector(robot.replace(M=robot.M * s)), gains)
             for s in scale]  # fmt: skip
    return common, items


def test_a_study_on_two_worker_processes_is_the_study_in_one(engine):
    settings = robustness.RobustnessSettings(runs=24, seed=3)
    alone = robustness.run_study(settings, threads=1)
    spread = robustness.run_study(settings, engine=engine)
    assert len(spread.records) == 2 * 2 * 24
    assert spread.records == alone.records  # every metric of every run, exactly
    assert robustness.summary_table(spread) == robustness.summary_table(alone)


def test_a_worker_killed_mid_campaign_loses_no_run_and_counts_none_twice(session):
    engine, client = session
    common, items = _campaign(64, duration=8.0)
    expected = campaign.run(common, items, _final_psi)
    killed = []

    def exit_soon():  # on the worker: its process ends a moment after it answers
        threading.Timer(0.01, os._exit, args=(1,)).start()

    def kill_one(line: str) -> None:
        if line.startswith("1/") and not killed:  # the first block back: the others running
            worker = sorted(client.scheduler_info()["workers"])[0]
            client.run(exit_soon, workers=[worker])
            killed.append(worker)

    dying = dataclasses.replace(engine, progress=kill_one)  # the same cluster
    got = campaign.run(common, items, _final_psi, engine=dying)
    assert killed and got == expected and len(got) == 64


def test_a_campaign_started_again_takes_its_finished_blocks_from_the_checkpoint(engine, tmp_path):
    common, items = _campaign(40)
    expected = campaign.run(common, items, _final_psi)
    lines = []

    def stop_after_two(line: str) -> None:
        lines.append(line)
        if line.startswith("2/"):
            raise KeyboardInterrupt  # the client dies

    first = dataclasses.replace(engine, checkpoint=tmp_path, progress=stop_after_two)
    with pytest.raises(KeyboardInterrupt):
        campaign.run(common, items, _final_psi, engine=first)
    assert len(list(tmp_path.glob("campaign-*-block-*.pickle"))) == 2
    assert not list(tmp_path.glob(".*"))  # nothing half-written
    lines.clear()
    again = dataclasses.replace(engine, checkpoint=tmp_path, progress=lines.append)
    got = campaign.run(common, items, _final_psi, engine=again)
    assert got == expected
    assert lines[0].startswith("5 blocks (2 from the checkpoint) on ")
    assert lines[1:] == [f"{k}/5 blocks" for k in range(3, 6)]
    # Other runs are another campaign: nothing of these is taken for them.
    other_common, other_items = _campaign(40, duration=3.0)
    blocks = [(other_items, _final_psi)], [(items, _final_psi)]
    assert campaign._campaign_key(campaign._run_block, other_common, blocks[0], "x") != (
        campaign._campaign_key(campaign._run_block, common, blocks[1], "x")
    )


def test_the_reduce_a_study_sends_is_the_one_it_keeps(engine):
    # robustness reduces with a partial of a module-level function (what a worker unpickles)
    reduce = functools.partial(study._measure, scenario="balance", psi0=0.2,
                               flat=scenarios.flat_coefficients())  # fmt: skip
    common, items = _campaign(8)
    assert campaign.run(common, items, reduce, engine=engine) == campaign.run(common, items,
                                                                             reduce)  # fmt: skip


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--workers", "2"], "--workers: for a study on Dask (--dask or --scheduler)"),
        (["--dask", "--threads", "2"], "--threads is this process's"),
        (
            ["--scheduler", "tcp://127.0.0.1:9", "--workers", "2"],
            "--workers sizes the LocalCluster",
        ),
        (["--dask", "--plant", "mujoco"], "the mujoco plant's runs stay in this process"),
    ],
)
def test_robustness_on_dask_refuses_what_does_not_fit_in_one_line(argv, message, capsys):
    assert cli.main(["robustness", "--runs", "2", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_an_unreachable_scheduler_is_named(capsys, monkeypatch):
    monkeypatch.setattr(campaign, "CONNECT_TIMEOUT", "1s")
    assert cli.main(["robustness", "--runs", "2", "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no Dask scheduler answers at tcp://127.0.0.1:9" in err[0], err


def test_a_batch_on_dask_is_the_batch_in_one_process(engine):
    (x0, yd, phid), items = _campaign(50, duration=3.0)
    settings, _, gains = items[0]
    p = np.array([item[1] for item in items])
    starts = np.tile(x0, (len(p), 1))
    alone = cloop.run_batch(starts, p, yd, phid, settings, gains, threads=1)
    spread = campaign.run_batch(starts, p, yd, phid, settings, gains, engine=engine)
    assert len(np.unique(alone.final_states[:, 0])) == len(p)  # each robot ends elsewhere
    for field in cloop.Batch._fields:
        np.testing.assert_array_equal(getattr(spread, field), getattr(alone, field))
