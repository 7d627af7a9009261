"""A ``.pomdp`` file with an unknown keyword: the error names the keyword's own line (its number
and its text), wherever it stands, never the entry before it (a ``values:`` line, a ``T:``
matrix), and the file is left as it was."""

from __future__ import annotations

import pytest
from conftest import tree_hashes

from samdp.pomdp import PomdpFormatError, parse_pomdp, read_pomdp

HEAD = "discount: 0.9\nvalues: reward\nstates: 2\nactions: 2\nobservations: 2\n"
T = "T: * identity\n"
O = "O: * uniform\n"  # noqa: E741
R = "R: * : * : * : * 1\n"
BAD = "bogus: 3"

# (the text before the bad line, the text after it): the bad line follows each kind of entry
PLACES = {
    "values": ("discount: 0.9\nvalues: reward\n", "states: 2\nactions: 2\nobservations: 2\n"
               + T + O + R),
    "discount": ("discount: 0.9\n", "values: reward\nstates: 2\nactions: 2\nobservations: 2\n"
                 + T + O + R),
    "states count": ("discount: 0.9\nvalues: reward\nstates: 2\n",
                     "actions: 2\nobservations: 2\n" + T + O + R),
    "states names": ("discount: 0.9\nvalues: reward\nstates: a b\n",
                     "actions: 2\nobservations: 2\n" + T + O + R),
    "start uniform": (HEAD + "start: uniform\n", T + O + R),
    "start vector": (HEAD + "start:\n0.5 0.5\n", T + O + R),
    "start include": (HEAD + "start include: 0 1\n", T + O + R),
    "T matrix": (HEAD + "T: 0\n1 0\n0 1\n", "T: 1 identity\n" + O + R),
    "T identity": (HEAD + T, O + R),
    "T row": (HEAD + "T: * : 0\n1 0\n", "T: * : 1\n0 1\n" + O + R),
    "T single entries": (HEAD + "T: 0 : 0 : 0 1\nT: 0 : 1 : 1 1\nT: 1 : 0 : 0 1\n",
                         "T: 1 : 1 : 1 1\n" + O + R),
    "O matrix": (HEAD + T + "O: *\n0.5 0.5\n0.5 0.5\n", R),
    "O single entries": (HEAD + T + "O: * : 0 : 0 1\nO: * : 1 : 1 1\n", R),
    "R matrix": (HEAD + T + O + "R: * : *\n1 1\n1 1\n", ""),
    "R single": (HEAD + T + O + R, ""),
}


@pytest.mark.parametrize("place", PLACES)
def test_unknown_keyword_names_its_own_line(place, tmp_path):
    before, after = PLACES[place]
    f = tmp_path / "bad.pomdp"
    f.write_text(before + BAD + "\n" + after)
    line = before.count("\n") + 1
    hashes = tree_hashes(tmp_path)
    with pytest.raises(PomdpFormatError) as info:
        read_pomdp(f)
    msg = str(info.value)
    assert info.value.line == line, msg
    assert msg.startswith(f"bad.pomdp, line {line}: unknown keyword 'bogus:'"), msg
    assert repr(BAD) in msg, msg  # the line's text
    assert "T:" in msg  # what an entry may start with
    assert tree_hashes(tmp_path) == hashes


@pytest.mark.parametrize("text,line,words", [
    ("discount: 0.9\nvalues: reward\nbogus\n", 3, ["unexpected 'bogus'", "'values: reward'"]),
    ("discount: 0.9\nvalues reward\nstates: 2\n", 2, ["'values' without its ':'"]),
    (HEAD + "T: *\n1 0\n0 1\nuniform: 1\n", 9, ["unknown keyword 'uniform:'"]),
    (HEAD + "start: 1\nbogus\n", 7, ["unexpected 'bogus'"]),
    ("discount: 0.9\nstates: a b\nactions: 2\nobservations: 2\nstart: a\nbogus\n", 6,
     ["unexpected 'bogus'", "'start: a'"]),
    (HEAD + "T: * : 0\n1 0 bogus: 2\n", 7, ["unknown keyword 'bogus:'", "'1 0 bogus: 2'"]),
])
def test_stray_word_or_missing_colon_names_its_own_line(text, line, words, tmp_path):
    f = tmp_path / "bad.pomdp"
    f.write_text(text)
    with pytest.raises(PomdpFormatError) as info:
        read_pomdp(f)
    msg = str(info.value)
    assert info.value.line == line, msg
    for w in words:
        assert w in msg, (w, msg)


def test_the_same_entries_without_the_bad_line_read():
    for before, after in PLACES.values():
        parse_pomdp(before + after)
