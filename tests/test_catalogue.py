"""Catalogue and task validation: errors name the field, the value and the allowed range."""

import pytest

from models.calibration import max_pass_depth_mm
from models.catalogue import Catalogue, default_catalogue
from models.errors import CatalogueError, ConfigError
from models.process import ProcessParams
from policy.tasks import (
    ENVELOPE_HARD_PASSES,
    Task,
    envelope_tasks,
    load_tasks,
    resolve_task_set,
    test_tasks,
    training_tasks,
)

COATING = """
[coating.TR-60]
preston_k = {k}
exponent_shift = 0.0
loading_max = 0.3
loading_volume_mm3 = 2000.0
abrasiveness = 1.0
density_g_cm3 = 1.2
"""


def test_shipped_catalogue_has_the_four_coatings_and_fepa_grits():
    cat = default_catalogue()
    assert sorted(cat.coatings) == ["TR-42A", "TR-42D", "TR-48", "TR-52"]
    assert sorted(cat.sandpapers) == [180, 240, 320, 400, 600, 800]


def test_unknown_coating_lists_the_known_ones():
    with pytest.raises(CatalogueError, match=r"^unknown coating 'TR-50'; known: TR-42A, TR-42D, TR-48, TR-52$"):
        default_catalogue().coating("TR-50")


def test_user_can_add_a_coating(tmp_path):
    path = tmp_path / "coatings.toml"
    path.write_text(COATING.format(k="2.0e-4"))
    cat = Catalogue.load(coatings_path=path)
    assert cat.coating("TR-60").preston_k == 2.0e-4


def test_out_of_range_catalogue_value_names_field_value_and_range(tmp_path):
    path = tmp_path / "coatings.toml"
    path.write_text(COATING.format(k="0.5"))
    with pytest.raises(
        CatalogueError,
        match=r"^coating catalogue file '.*': coating\.TR-60\.preston_k = 0\.5 is out of range; allowed: a finite "
        r"number in \[1e-06, 0\.01\]$",
    ):
        Catalogue.load(coatings_path=path)


def test_missing_and_unknown_catalogue_fields_are_named(tmp_path):
    path = tmp_path / "coatings.toml"
    path.write_text(COATING.format(k="1e-4").replace("abrasiveness", "abrasivness"))
    with pytest.raises(
        CatalogueError, match=r"coating\.TR-60\.abrasivness: unknown key; did you mean 'abrasiveness'\?"
    ):
        Catalogue.load(coatings_path=path)


def test_sandpaper_grit_outside_fepa_range_is_refused(tmp_path):
    text = (default_catalogue_text := (Catalogue.load.__globals__["CATALOGUE_DIR"] / "sandpapers.toml").read_text())
    path = tmp_path / "s.toml"
    path.write_text(default_catalogue_text.replace("[sandpaper.800]", "[sandpaper.1200]"))
    assert text
    with pytest.raises(
        CatalogueError, match=r"sandpaper\.1200\.grit = 1200 is out of range; allowed: a whole number in \[180, 800\]"
    ):
        Catalogue.load(sandpapers_path=path)


def test_process_params_refuse_force_outside_range():
    with pytest.raises(ConfigError, match=r"^force_n = 70 N is out of range; allowed \[15, 65\] N$"):
        ProcessParams(70, 300, 5)


def test_paper_task_sets_have_24_and_5_tasks_that_validate():
    train, test = training_tasks(), test_tasks()
    assert len(train) == 24 and len(test) == 5
    assert len({(t.coating, t.target_mm, t.grit) for t in train}) == 24
    for t in train + test:
        t.validate()
        assert 0.7 <= t.k_factor <= 1.3


def test_envelope_tasks_cover_the_catalogue_and_can_each_be_finished():
    """Every coating and grit of the catalogue; allowances within the task's hardest passes; one seed, one set."""
    cat = default_catalogue()
    tasks = envelope_tasks(3, n=48)
    assert {t.coating for t in tasks} == set(cat.coatings) and {t.grit for t in tasks} == set(cat.sandpapers)
    for t in tasks:
        t.validate(cat)
        cap = ENVELOPE_HARD_PASSES * t.k_factor * max_pass_depth_mm(cat, t.coating, t.grit, t.usage_s)
        assert t.thickness_mm[1] - t.target_mm <= max(cap, 0.6) + 0.31, t
    assert [t.name for t in resolve_task_set("envelope", 3).tasks] == [t.name for t in tasks]
    assert envelope_tasks(3) == tasks and envelope_tasks(4) != tasks


def test_invalid_task_value_names_field_value_and_range(tmp_path):
    with pytest.raises(
        ConfigError, match=r"^task\.target_mm = 5\.0 mm is out of range; allowed: a finite number in \[0\.2, 3\] mm$"
    ):
        Task("x", "TR-48", 5.0, 320, 10.0, (6.0, 7.0))
    path = tmp_path / "tasks.toml"
    path.write_text(
        '[[task]]\nname="a"\ncoating="TR-48"\ntarget_mm=0.8\ngrit=333\nusage_s=1.0\nthickness_mm=[1.5, 2.0]\n'
    )
    with pytest.raises(
        CatalogueError, match=r"task\[0\] \(a\)\.grit = 333: unknown sandpaper grit 333; known: 180, 240, "
    ):
        load_tasks(path)


def test_shipped_example_task_file_loads():
    tasks = load_tasks(Catalogue.load.__globals__["CATALOGUE_DIR"].parent / "tasks" / "example.toml")
    assert tasks[0].name == "bay3-TR48" and tasks[0].k_factor == 1.1
