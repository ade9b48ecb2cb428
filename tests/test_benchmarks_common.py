"""The results-page writer of the benchmarks (benchmarks/common.py): a section replaced or
appended, the rest kept."""
from benchmarks.__main__ import SCRIPTS, scripts
from benchmarks.common import PAGES, ROOT, Outputs, relative, write_results_section

PAGE = ["# Title", "", "Introduction.", "", "## A", "", "a, by hand", "", "## B", "", "b old",
        "", "## C", "", "c"]


def test_a_section_is_replaced_up_to_the_next_one_and_the_others_are_kept(tmp_path):
    page = tmp_path / "RESULTS.md"
    page.write_text("\n".join(PAGE) + "\n")
    write_results_section(page, ["## B", "", "b new", "b new, second line"], ["# Other title"])
    assert page.read_text().split("\n") == [*PAGE[:10], "b new", "b new, second line", "",
                                            *PAGE[12:], ""]


def test_a_new_section_is_appended_and_a_new_page_starts_with_its_head(tmp_path):
    page = tmp_path / "RESULTS.md"
    write_results_section(page, ["## A", "", "a"], ["# Title", "", "Introduction."])
    write_results_section(page, ["## B", "", "b"], ["# Title", "", "Introduction."])
    assert page.read_text() == "# Title\n\nIntroduction.\n\n## A\n\na\n\n## B\n\nb\n"
    bare = tmp_path / "bare.md"
    write_results_section(bare, ["## A", "", "a"])
    assert bare.read_text() == "## A\n\na\n"


def test_outputs_go_to_the_committed_places_or_all_under_out(tmp_path):
    script = ROOT / "benchmarks" / "fits" / "inverse.py"
    committed = Outputs(script)
    assert committed.page("inverse") == PAGES / "inverse.md"
    assert committed.data("inverse_coverage.json") == script.parent / "inverse_coverage.json"
    out = Outputs(script, tmp_path / "out")
    page = out.page("inverse")
    assert page == tmp_path / "out" / "inverse.md"
    assert page.read_text() == (PAGES / "inverse.md").read_text()  # a copy to update
    assert out.data("runs/a.json") == tmp_path / "out" / "runs" / "a.json"
    assert (tmp_path / "out" / "runs").is_dir()
    assert out.stored("inverse_coverage.json") == script.parent / "inverse_coverage.json"


def test_committed_paths_are_relative_to_the_repository(tmp_path):
    assert relative(ROOT / "benchmarks" / "fits" / "eds_fit_spectrum.csv") == \
        "benchmarks/fits/eds_fit_spectrum.csv"
    assert relative(ROOT / "rbc_ngs" / "data" / "mills2004_optical_tweezers.csv") == \
        "rbc_ngs/data/mills2004_optical_tweezers.csv"
    assert relative(tmp_path / "x.csv") == str((tmp_path / "x.csv").resolve())


def test_every_benchmark_script_is_run_by_make_bench():
    assert scripts() == list(SCRIPTS)


def test_no_committed_json_of_the_benchmarks_holds_an_absolute_path():
    for path in (ROOT / "benchmarks").rglob("*.json"):
        text = path.read_text()
        assert str(ROOT) not in text and '"/' not in text, path
