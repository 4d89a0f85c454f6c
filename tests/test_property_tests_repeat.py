"""The property tests are deterministic: the same examples on every run of the suite (tests/conftest.py's profile)."""

from hypothesis import given
from hypothesis import strategies as st


def drawn_examples() -> list:
    drawn = []

    @given(st.lists(st.floats(allow_nan=True), max_size=8), st.integers())
    def record(values, number):
        drawn.append((repr(values), number))

    record()
    return drawn


def test_a_property_test_draws_the_same_examples_each_time_it_runs():
    first, second = drawn_examples(), drawn_examples()
    assert len(first) > 10
    assert first == second
