"""Issue 13, finding 8 (YAML): one reader for every YAML file lrsim takes (config, protocol,
the bridge's config: ``sessions.config.read_located``), bounded in bytes and in the nodes its
anchors and aliases expand to. Before: a 340-byte alias bomb of 6 levels took 33 s, 7 levels
more than 100 s, a 15 MB list more than 60 s and 1.4 GB; now each is one line, exit 2, within
the limits of ``limited`` (a timeout well below those times and a 3 GB address-space cap)."""

from __future__ import annotations

import time

import pytest
from limited import lrsim, python

from plant.errors import ConfigError
from sessions.config import MAX_YAML_BYTES, MAX_YAML_NODES, parse_located

#: Each case is refused in well under a second; the process's start is the most of this.
LIMIT_S = 20.0


def bomb(levels: int, top: str = "timing") -> str:
    """The "billion laughs": each level a list of ten aliases of the one below."""
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, levels + 1):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    lines.append(f"{top}: *a{levels}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("levels", [6, 7, 9])
def test_an_alias_bomb_config_is_refused_in_one_line(tmp_path, levels):
    f = tmp_path / "bomb.yaml"
    f.write_text(bomb(levels))
    assert f.stat().st_size < 600
    line = lrsim("config", "--config", str(f), timeout=LIMIT_S).one_line_refusal()
    assert line.startswith(f"lrsim config: {f}:")
    assert f"more than {MAX_YAML_NODES} values once its anchors and aliases are expanded" in line


@pytest.mark.parametrize("levels", [6, 7])
def test_an_alias_bomb_bridge_config_is_refused_in_one_line(tmp_path, levels):
    f = tmp_path / "bomb.yaml"
    f.write_text(bomb(levels, "bridge"))
    line = lrsim("bridge", "--config", str(f), "--max-seconds", "0.1",
                 timeout=LIMIT_S).one_line_refusal()
    assert "anchors and aliases" in line


@pytest.mark.parametrize("levels", [6, 7])
def test_an_alias_bomb_protocol_is_refused_in_one_line(tmp_path, levels):
    f = tmp_path / "bomb.yaml"
    f.write_text(bomb(levels, "conditions"))
    r = python(
        "import sys\n"
        "from plant.errors import ConfigError\n"
        "from sessions.session import load_protocol\n"
        "try:\n"
        "    load_protocol(sys.argv[1])\n"
        "except ConfigError as exc:\n"
        "    print(exc, file=sys.stderr); sys.exit(2)\n", str(f), timeout=LIMIT_S)
    assert "anchors and aliases" in r.one_line_refusal()


def test_a_15_mb_list_is_refused_before_it_is_parsed(tmp_path):
    f = tmp_path / "big.yaml"
    f.write_text("disturbance:\n  harmonics: [" + ",".join(["3"] * 7_500_000) + "]\n")
    line = lrsim("config", "--config", str(f), timeout=LIMIT_S).one_line_refusal()
    assert line == (f"lrsim config: {f}: more than {MAX_YAML_BYTES} bytes is too big for a "
                    "config file of lrsim")


def test_a_long_list_within_the_byte_limit_stops_at_the_node_limit(tmp_path):
    f = tmp_path / "long.yaml"
    f.write_text("disturbance:\n  harmonics: [" + ",".join(["3"] * 60_000) + "]\n")
    assert f.stat().st_size < MAX_YAML_BYTES
    line = lrsim("config", "--config", str(f), timeout=LIMIT_S).one_line_refusal()
    assert f"{f}:2: more than {MAX_YAML_NODES} values" in line


def test_dev_zero_as_a_config_is_refused_not_read():
    line = lrsim("config", "--config", "/dev/zero", timeout=LIMIT_S).one_line_refusal()
    assert "too big for a config file" in line


def test_a_folder_as_a_config_is_one_line(tmp_path):
    line = lrsim("config", "--config", str(tmp_path), timeout=LIMIT_S).one_line_refusal()
    assert line == f"lrsim config: {tmp_path}: is a folder, not a config file"


def test_anchors_within_the_limit_still_work():
    """Aliases are YAML: a config that shares a mapping between two keys is read as before."""
    loc = parse_located("x: &s {K_t_y: 1.0, K_t_phi: 0.0}\npilot:\n  sets: {A: *s, B: *s}\n",
                        "u.yaml")
    sets = loc.value["pilot"].value["sets"].value
    assert sets["A"].value["K_t_y"].value == 1.0 and sets["B"].value["K_t_phi"].value == 0.0


def test_the_node_count_counts_the_expansion_exactly():
    """Level i of the bomb expands to 10^(i+1) + ... + 1 nodes: 2 levels (about 2 400 nodes
    in all) are read, a level of 11 111 nodes is refused (the count is the expansion's)."""
    parse_located(bomb(2), "b.yaml")
    with pytest.raises(ConfigError, match="anchors and aliases"):
        parse_located(bomb(3), "b.yaml")
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="anchors and aliases"):
        parse_located(bomb(12), "b.yaml")
    assert time.perf_counter() - t0 < LIMIT_S
