"""One word, one meaning: every keyword of a public signature and every CLI flag is a
word of `jaxik._vocabulary.WORDS`, and docs/vocabulary.md is that table, with where
each word appears (run ``python tests/test_vocabulary.py`` to rewrite the page)."""

import argparse
import inspect
import pathlib
import sys

import jaxik as jk
from jaxik._cli import build_parser
from jaxik._solver import AbstractSolver
from jaxik._vocabulary import WORDS

PAGE = pathlib.Path(__file__).parent.parent / "docs" / "vocabulary.md"
HEAD = """# Vocabulary

Every keyword of jaxik's public functions, classes and methods, and every CLI flag (a
flag is the word with `-` for `_`), means one thing wherever it appears. Budgets are
`max_…`; `steps` and `restarts` are only ever counts a result reports. This table is
checked by `tests/test_vocabulary.py`: a keyword outside it fails the suite.

| word | meaning | where |
|---|---|---|
"""


def _callables():
    """(label, callable) of every public function, constructor and method; a solver's
    step-rule methods are the custom-solver interface (docs/custom-solver.md), not
    keywords a user passes, so only solver constructors count."""
    for name in jk.__all__:
        obj = getattr(jk, name)
        if inspect.isfunction(obj):
            yield name, obj
        elif inspect.isclass(obj):
            solver = issubclass(obj, AbstractSolver)
            own = [c for c in reversed(obj.__mro__) if c.__module__.startswith("jaxik")]
            members = {a: v for c in own for a, v in vars(c).items()}  # inherited too
            for attr, value in members.items():
                public = attr == "__init__" or (not attr.startswith("_") and not solver)
                if public and (inspect.isfunction(value) or isinstance(value, classmethod)):
                    label = name if attr == "__init__" else f"{name}.{attr}"
                    yield label, getattr(obj, attr)


def _used() -> dict[str, list[str]]:
    used: dict[str, list[str]] = {}
    for label, f in _callables():
        for p in inspect.signature(f).parameters.values():
            if p.name in ("self", "cls") or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            used.setdefault(p.name, []).append(f"`{label}`")
    for action in build_parser()._actions:
        if isinstance(action, argparse._SubParsersAction):
            for command, sub in action.choices.items():
                for a in sub._actions:
                    flags = [o for o in a.option_strings if o.startswith("--") and o != "--help"]
                    words = [o[2:].replace("-", "_") for o in flags] or [a.dest]
                    for w in words:
                        if w != "help":
                            used.setdefault(w, []).append(f"`jaxik {command}`")
    return used


def page() -> str:
    used = _used()
    rows = []
    for word in sorted(WORDS):
        where = ", ".join(dict.fromkeys(used.get(word, [])))
        meaning = WORDS[word].replace("|", "\\|")
        rows.append(f"| `{word}` | {meaning} | {where} |")
    return HEAD + "\n".join(rows) + "\n"


def test_every_keyword_and_flag_is_a_word_of_the_table():
    unknown = {w: where for w, where in _used().items() if w not in WORDS}
    assert not unknown, f"keywords outside jaxik._vocabulary.WORDS: {unknown}"


def test_every_word_of_the_table_is_used():
    unused = sorted(set(WORDS) - set(_used()) - {"steps", "restarts"} - _RESULT_FIELDS)
    assert not unused, f"words nobody uses: {unused}"


_RESULT_FIELDS = {"error", "converged", "result", "effector", "key_error", "key_converged"}


def test_the_docs_page_is_the_table():
    assert PAGE.read_text() == page(), "run `python tests/test_vocabulary.py` to rewrite it"


def test_budgets_are_max_and_counts_are_results():
    for label, f in _callables():
        params = inspect.signature(f).parameters
        if label in ("Solution", "Motion"):
            assert "steps" in params  # a count taken
            continue
        assert "steps" not in params and "restarts" not in params, label


if __name__ == "__main__":
    PAGE.write_text(page())
    sys.exit(0)
