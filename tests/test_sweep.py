"""Sweeps in process and on a local Ray: finished jobs are never redone, each result is counted once."""

from __future__ import annotations

import json

import pytest
from sweep_support import failing_job, noting_job, sleep_job

from models.errors import ConfigError, Interrupted, SweepError
from policy.sweep import Job, SweepOptions, attempts, run_sweep
from policy.sweep import runner as sweep_runner
from policy.sweep.job import ProgressNote, execute, running_line
from policy.sweep.ray_backend import OBJECT_STORE_BYTES, local_ray_settings, ray_available

IN_PROCESS = SweepOptions(workers=1)


def _jobs(n: int, seconds: float = 0.0) -> list[Job]:
    return [Job(f"seed{i}", sleep_job, {"seed": i, "seconds": seconds}) for i in range(n)]


def test_a_sweep_in_parts_runs_each_job_once_and_resumes_from_the_finished(tmp_path, capsys):
    jobs = _jobs(4)
    first = run_sweep(jobs, tmp_path, SweepOptions(workers=1, max_jobs=2), progress=False)
    assert first.ran == ["seed0", "seed1"] and first.missing == ["seed2", "seed3"] and not first.complete
    second = run_sweep(jobs, tmp_path, IN_PROCESS, progress=False)
    assert second.reused == ["seed0", "seed1"] and second.ran == ["seed2", "seed3"] and second.complete
    assert [second.metrics(f"seed{i}")["square"] for i in range(4)] == [0, 1, 4, 9]
    assert [len(attempts(tmp_path / f"seed{i}")) for i in range(4)] == [1, 1, 1, 1]
    out = capsys.readouterr().out
    assert "sweep: 4 jobs, 2 finished earlier, 2 to run in process" in out
    assert "sweep: seed3 done in" in out
    third = run_sweep(jobs, tmp_path, IN_PROCESS, progress=False)
    assert third.ran == [] and len(third.records) == 4


def test_a_job_of_changed_settings_runs_again(tmp_path):
    run_sweep(_jobs(1), tmp_path, IN_PROCESS, progress=False)
    changed = [Job("seed0", sleep_job, {"seed": 5, "seconds": 0.0})]
    done = run_sweep(changed, tmp_path, IN_PROCESS, progress=False)
    assert done.ran == ["seed0"] and done.metrics("seed0")["square"] == 25
    assert len(attempts(tmp_path / "seed0")) == 2
    record = json.loads((tmp_path / "seed0" / "result.json").read_text())
    assert record["attempt"] == 2 and record["spec"]["kwargs"] == {"seed": 5, "seconds": 0.0}


def test_a_failing_job_stops_the_sweep_naming_it_and_the_finished_are_kept(tmp_path):
    jobs = [Job(f"seed{i}", failing_job, {"seed": i}) for i in range(3)]
    with pytest.raises(SweepError, match=r"^job seed1 failed: seed 1 refuses$"):
        run_sweep(jobs, tmp_path, IN_PROCESS, progress=False)
    assert (tmp_path / "seed0" / "result.json").is_file()
    assert not (tmp_path / "seed1" / "result.json").exists() and not (tmp_path / "seed2").exists()


def test_ctrl_c_stops_the_sweep_and_says_what_it_kept(tmp_path, monkeypatch):
    calls = []

    def interrupting(job, root):
        calls.append(job.key)
        if job.key == "seed1":
            raise KeyboardInterrupt("SIGTERM")
        return sweep_runner.execute(job, str(root))

    monkeypatch.setattr(sweep_runner, "_in_process", interrupting)
    with pytest.raises(Interrupted, match=r"sweep stopped by SIGTERM: 1 of 3 jobs finished and kept") as info:
        run_sweep(_jobs(3), tmp_path, IN_PROCESS, progress=False)
    assert calls == ["seed0", "seed1"]
    assert info.value.kept == (tmp_path / "seed0" / "result.json",)


@pytest.mark.parametrize(
    ("keys", "message"),
    [
        (["a", "a"], "two jobs of one sweep share the key 'a'"),
        (["../x"], "job key '../x' must be a relative folder path"),
        (["/abs"], "job key '/abs' must be a relative folder path"),
    ],
)
def test_bad_job_keys_are_refused_before_any_job_runs(tmp_path, keys, message):
    jobs = [Job(k, sleep_job, {"seed": 0, "seconds": 0.0}) for k in keys]
    with pytest.raises(ConfigError, match=message):
        run_sweep(jobs, tmp_path / "root", IN_PROCESS, progress=False)
    assert not any((tmp_path / "root").rglob("attempts.jsonl"))


def test_without_ray_workers_above_one_are_refused_and_the_default_runs_in_process(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sweep_runner, "ray_available", lambda: False)
    with pytest.raises(SweepError, match=r"Ray is not installed.*pip install -e \"\.\[cluster\]\""):
        run_sweep(_jobs(2), tmp_path, SweepOptions(workers=2), progress=False)
    assert not (tmp_path / "seed0").exists()
    done = run_sweep(_jobs(2), tmp_path, SweepOptions(), progress=False)
    assert done.backend == "in process" and done.ran == ["seed0", "seed1"]


def test_the_object_store_moves_to_disk_when_dev_shm_is_small():
    small, note = local_ray_settings(2, shm_free_bytes=64 * 2**20)
    assert small["num_cpus"] == 2 and small["object_store_memory"] == OBJECT_STORE_BYTES
    assert "_plasma_directory" in small and "(/dev/shm has 64 MiB free)" in note
    roomy, note = local_ray_settings(1, shm_free_bytes=8 * 2**30)
    assert "_plasma_directory" not in roomy and note.endswith("in /dev/shm)")


@pytest.mark.skipif(not ray_available(), reason="needs the [cluster] extra (ray)")
def test_a_local_ray_with_two_workers_runs_every_job_once_on_both(tmp_path):
    done = run_sweep(_jobs(4, seconds=2.0), tmp_path, SweepOptions(workers=2), progress=False)
    assert done.backend.startswith("a local Ray with 2 workers") and done.startup_s > 0
    assert sorted(done.ran) == [f"seed{i}" for i in range(4)] and len(done.records) == 4
    assert [done.metrics(f"seed{i}")["square"] for i in range(4)] == [0, 1, 4, 9]
    pids = {a["pid"] for i in range(4) for a in attempts(tmp_path / f"seed{i}")}
    assert len(pids) == 2  # both workers took jobs, each job once
    assert all(len(attempts(tmp_path / f"seed{i}")) == 1 for i in range(4))


@pytest.mark.skipif(not ray_available(), reason="needs the [cluster] extra (ray)")
def test_an_address_where_no_ray_head_answers_is_refused_at_once(tmp_path):
    from sweep_support import free_port

    address = f"127.0.0.1:{free_port()}"
    with pytest.raises(SweepError, match=rf"^no Ray head answers at --address {address}: Connection refused"):
        run_sweep(_jobs(2), tmp_path, SweepOptions(address=address), progress=False)
    assert not list(tmp_path.rglob("attempts.jsonl"))


def test_the_running_line_names_this_run_s_unfinished_jobs_with_their_share_done(tmp_path):
    jobs = [Job(f"seed{i}", sleep_job, {"seed": i, "seconds": 0.0}) for i in range(4)]
    execute(jobs[0], str(tmp_path))  # finished: not running
    for job in jobs[1:3]:  # started in this run: seed1 with a note, seed2 without one yet
        (tmp_path / job.key).mkdir()
        (tmp_path / job.key / "attempts.jsonl").write_text(json.dumps({"started": 2000.0}) + "\n")
    ProgressNote(tmp_path / "seed1", 8)(2, force=True)
    (tmp_path / "seed3").mkdir()  # its last attempt was in an earlier run of the sweep
    (tmp_path / "seed3" / "attempts.jsonl").write_text(json.dumps({"started": 500.0}) + "\n")
    ProgressNote(tmp_path / "seed3", 8)(6, force=True)
    assert running_line(tmp_path, jobs, since=1000.0) == "seed1 25 %, seed2"
    assert running_line(tmp_path, jobs, since=3000.0) == ""


@pytest.mark.skipif(not ray_available(), reason="needs the [cluster] extra (ray)")
def test_on_ray_the_bar_shows_how_far_the_running_jobs_are(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sweep_runner, "PROGRESS_EVERY_S", 0.2)
    jobs = [Job(f"seed{i}", noting_job, {"seed": i, "seconds": 3.0}) for i in range(2)]
    done = run_sweep(jobs, tmp_path, SweepOptions(workers=2), progress=True)
    assert done.complete and done.backend.startswith("a local Ray")
    bar = capsys.readouterr().err
    assert "seed0 50 %" in bar and "seed1 50 %" in bar
