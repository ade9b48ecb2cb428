"""The results-page writer of the benchmarks (benchmarks/common.py): a section replaced or
appended, the rest kept."""
from benchmarks.common import write_results_section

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
