"""No import cycles among our modules: lazy imports inside functions and imports for type
hints count too, so every module can be read (and imported) after the modules it uses."""
from tests.import_graph import cycles, import_graph


def test_our_packages_have_no_import_cycle():
    assert cycles(import_graph()) == []


def test_the_cycle_finder_finds_a_cycle_through_several_modules():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
