"""The report's jobs: one per decision maker x seed and learner x target x seed, specs that hold only what counts."""

from __future__ import annotations

from dataclasses import replace

from policy.report import T5_ALGOS, T7_ALGOS, ReportConfig
from policy.report_jobs import T7_ORDER, check_settings_classified, report_jobs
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
