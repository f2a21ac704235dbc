"""The report's jobs: one per decision maker x seed and learner x target x seed, specs that hold only what counts."""

from __future__ import annotations

from dataclasses import replace

from policy.report import T5_ALGOS, T7_ALGOS, ReportConfig
from policy.report_cli import wall_lines
from policy.report_jobs import T7_ORDER, check_settings_classified, job_times, report_jobs
from policy.sweep import SweepResult
from policy.sweep.job import spec_of, spec_sha256


def test_every_report_setting_is_classified_for_the_job_specs():
    assert check_settings_classified() == []


def test_the_report_has_a_job_per_decision_maker_seed_and_target(tmp_path):
    cfg = ReportConfig(seeds=2)
    jobs = report_jobs(cfg, tmp_path)
    assert len(jobs) == 2 * len(T7_ALGOS) + 2 * len(cfg.t5_targets) * len(T5_ALGOS)
    assert jobs[0].key == "t7-960000/sac/seed0" and jobs[-1].key == "t5-10000/trpo/H1.2/seed1"
    assert sorted(T7_ORDER) == sorted(T7_ALGOS)  # every decision maker is scheduled, once
    assert [j.key for j in jobs[: 2 * len(T7_ORDER)]][:3] == [
        "t7-960000/sac/seed0",
        "t7-960000/sac/seed1",
        "t7-960000/maml-ppo-be/seed0",
    ]


def test_more_seeds_keep_the_specs_of_the_first_and_other_zones_change_only_table7(tmp_path):
    def specs(cfg):
        return {j.key: spec_sha256(spec_of(j)) for j in report_jobs(cfg, tmp_path)}

    base = specs(ReportConfig(seeds=2))
    more = specs(ReportConfig(seeds=3))
    assert all(more[k] == v for k, v in base.items()) and len(more) > len(base)
    zones = specs(replace(ReportConfig(seeds=2), zones=50))
    changed = {k for k in base if zones[k] != base[k]}
    assert changed == {k for k in base if k.startswith("t7-")}


def test_job_times_count_resumed_runs_earlier_parts_and_name_the_untimed(tmp_path):
    jobs = report_jobs(ReportConfig(seeds=1), tmp_path)
    keys = [j.key for j in jobs]
    sac, ppo, mb = (f"t7-960000/{a}/seed0" for a in ("sac", "ppo", "model-based"))

    def budget(total, here, timed):
        return {
            "requested_transitions": 960_000,
            "train_wall_s": total,
            "train_wall_s_here": here,
            "train_parts_timed": timed,
        }

    records = {k: {"wall_s": 10.0, "attempt": 1, "metrics": {}} for k in keys}
    records[sac] = {"wall_s": 100.0, "attempt": 3, "metrics": {"budget": budget(700.0, 90.0, True)}}
    records[ppo] = {
        "wall_s": 50.0,
        "attempt": 2,
        "metrics": {"budget": {"requested_transitions": 1, "train_wall_s": 40.0}},
    }
    records[mb]["metrics"] = {"budget": dict.fromkeys(("requested_transitions", "train_wall_s"))}
    times = job_times(jobs, SweepResult(records, ran=[sac]))
    assert times["jobs_wall_s"] == 10.0 * (len(keys) - 2) + 150.0 and times["jobs_wall_s_this_run"] == 100.0
    assert times["earlier_parts_s"] == 610.0  # SAC's two stopped attempts
    assert times["untimed_jobs"] == 1  # PPO: two attempts, results made before parts were timed
    line = " ".join(wall_lines(200.0, False, {**times, "backend": "local Ray", "startup_s": 3.0}))
    assert "trained 610 s more in those attempts" in line and "1 job resumed from attempts made before" in line
