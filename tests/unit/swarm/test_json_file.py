"""swarm/json_file.py: a JSON file's faults, each in one line that says where."""

from __future__ import annotations

import pytest

from swarm.json_file import BadJsonFile, read_json


def test_a_good_file_reads(tmp_path):
    f = tmp_path / "c.json"
    f.write_text('{"a": [1, 2]}')
    assert read_json(f, "config") == {"a": [1, 2]}


@pytest.mark.parametrize(
    "text,said",
    [
        ('{"a": [1, 2', "config {} is not valid JSON at line 1, column 12 (cut short?)"),
        ('{"a": "unterminat', "config {} is not valid JSON at line 1, column 7 (cut short?)"),
        ('{"a": 1,,\n "b": 2}', "config {} is not valid JSON at line 1, column 9"),
        ("", "config {} is empty"),
        ("  \n", "config {} is empty"),
    ],
)
def test_each_fault_is_one_line_that_says_where(tmp_path, text, said):
    f = tmp_path / "c.json"
    f.write_text(text)
    with pytest.raises(BadJsonFile) as info:
        read_json(f, "config")
    assert str(info.value) == said.format(f)


def test_missing_a_folder_or_not_text(tmp_path):
    with pytest.raises(BadJsonFile, match=r"^agent config .*none\.json not found$"):
        read_json(tmp_path / "none.json", "agent config")
    with pytest.raises(BadJsonFile, match=r"is a folder, not a file$"):
        read_json(tmp_path, "config")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(BadJsonFile, match=r"^cannot read config .*bin\.json: not text$"):
        read_json(tmp_path / "bin.json", "config")
