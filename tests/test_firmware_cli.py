"""firmware_sim's command line in-process: --nodes parsing, one-line usage errors (exit 2)."""

import pytest

from firmware_sim import cli
from stewart_common.errors import InputError


def test_nodes_lists_and_ranges():
    assert cli.parse_nodes("1-6") == (1, 2, 3, 4, 5, 6)
    assert cli.parse_nodes("2-4,6") == (2, 3, 4, 6)
    assert cli.parse_nodes("5,1,3") == (1, 3, 5)


@pytest.mark.parametrize("nodes, node", [("1,1", 1), ("1-3,2", 2), ("4, 4-5", 4)])
def test_a_node_id_given_twice_is_one_line_exit_2(nodes, node, capsys, tmp_path):
    with pytest.raises(InputError, match=f"^--nodes: node {node} given twice$"):
        cli.parse_nodes(nodes)
    # a missing --config: should --nodes pass, main fails on the file instead of running the nodes
    argv = ["--interface", "virtual", "--can", "x", "--nodes", nodes, "--config", str(tmp_path / "none.yaml")]
    assert cli.main(argv) == 2
    assert capsys.readouterr().err == f"firmware_sim: error: --nodes: node {node} given twice\n"
