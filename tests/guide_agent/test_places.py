"""What people call places: the matcher alone, on a small hand-made list of destinations with
titles and aliases, and on the words the built-in mall and lab give their destinations."""

from __future__ import annotations

import pytest

from guide_agent.places import THRESHOLD, PlaceMatcher, normalize
from svp.scenario import DestinationSpec, load_scenario


def _dest(name: str, title: str | None = None, aliases: list[str] | None = None) -> DestinationSpec:
    return DestinationSpec.model_validate(
        {
            "name": name,
            "title": title,
            "aliases": aliases or [],
            "position": [0.0, 0.0],
            "routes": [{"landmark": "sign"}],
        }
    )


PLACES = [
    _dest("l1", "Bakery", ["bread"]),
    _dest("l2", "Bookshop", ["bookstore"]),
    _dest("l3", "Pharmacy", ["chemist"]),
    _dest("c2", "Shoe shop"),
    _dest("c3", "Toy shop"),
    _dest("cafe", "Café", ["coffee"]),
    _dest("lifts", "Elevators", ["lift"]),
    _dest("office_1", "Office 1"),
    _dest("office_2", "Office 2"),
    _dest("meeting_room"),
    _dest("lockers", "the lockers"),
    _dest("hall"),
    _dest("large_hall", "Large hall"),
]


@pytest.fixture(scope="module")
def matcher() -> PlaceMatcher:
    return PlaceMatcher(PLACES)


@pytest.mark.parametrize(
    ("words", "expected"),
    [
        # a name, a title, an alias, in any case
        ("l2", "l2"),
        ("Bookshop", "l2"),
        ("BOOKSTORE", "l2"),
        ("lift", "lifts"),
        ("Lifts", "lifts"),
        ("elevators", "lifts"),
        ("the elevator", "lifts"),
        # the start of a word, a plural, typos, accents
        ("books", "l2"),
        ("book shop", "l2"),
        ("bokshop", "l2"),
        ("bookshpo", "l2"),
        ("pharmcy", "l3"),
        ("bakey", "l1"),
        ("shoes", "c2"),
        ("toys", "c3"),
        ("cafe", "cafe"),
        ("Café", "cafe"),
        ("coffe", "cafe"),
        # a name's underscores are spaces; filler words do not count
        ("meeting room", "meeting_room"),
        ("where is the meeting room please", "meeting_room"),
        ("lockers", "lockers"),
        ("office 2", "office_2"),
        ("office2", "office_2"),
        # a word equal to one destination's beats another's that contains it
        ("hall", "hall"),
        ("large hall", "large_hall"),
    ],
)
def test_hits(matcher: PlaceMatcher, words: str, expected: str) -> None:
    match = matcher.match(words)
    assert match.destination == expected, match.candidates
    assert match.best is not None and match.best.name == expected
    assert match.best.score >= THRESHOLD


@pytest.mark.parametrize(
    "words", ["zzz", "xyz", "moon", "pizza", "parking", "x", "a", "the", "ice", "information"]
)
def test_misses_offer_the_closest_real_destinations(matcher: PlaceMatcher, words: str) -> None:
    match = matcher.match(words)
    assert match.destination is None and not match.ambiguous
    assert len(match.candidates) == 3
    names = [d.name for d in PLACES]
    assert all(c.name in names for c in match.candidates)
    scores = [c.score for c in match.candidates]
    assert scores == sorted(scores, reverse=True) and scores[0] < THRESHOLD
    reason = match.reason()
    assert reason.startswith(f"unknown destination {words!r}; did you mean: ")
    assert reason.endswith("?") and "\n" not in reason


@pytest.mark.parametrize(
    ("words", "among"),
    [
        ("shop", {"c2", "c3"}),  # two destinations called "... shop"
        ("office", {"office_1", "office_2"}),
        ("office 3", {"office_1", "office_2"}),  # no office 3: both are as close
        ("bakery or pharmacy", {"l1", "l3"}),
    ],
)
def test_ambiguous_words_pick_nothing_and_name_every_close_one(
    matcher: PlaceMatcher, words: str, among: set[str]
) -> None:
    match = matcher.match(words)
    assert match.destination is None and match.ambiguous
    assert among <= {c.name for c in match.candidates}
    assert "could be several destinations; did you mean: " in match.reason()


def test_suggestions_name_titles_with_their_names(matcher: PlaceMatcher) -> None:
    match = matcher.match("bakry")
    assert match.destination == "l1"
    assert match.best is not None and match.best.label == "Bakery (l1)"
    labels = [c.label for c in matcher.match("shop").candidates]
    assert labels[:2] == ["Shoe shop (c2)", "Toy shop (c3)"], labels
    # a destination without a title is shown by its name alone
    assert PlaceMatcher([_dest("hall")]).match("zzz").did_you_mean() == "did you mean: hall?"
    assert PlaceMatcher([_dest("meeting_room")]).match("zzz").candidates[0].label == (
        "meeting room"
    )


def test_a_name_as_it_is_needs_no_fuzz(matcher: PlaceMatcher) -> None:
    match = matcher.match("office_1")
    assert match.exact and match.destination == "office_1"
    assert not matcher.match("Office 1").exact


def test_no_destinations_is_a_miss_with_a_reason() -> None:
    match = PlaceMatcher([]).match("bookshop")
    assert match.destination is None and match.candidates == ()
    assert match.reason() == "unknown destination 'bookshop'; this scenario has no destinations"


def test_the_threshold_is_checked_and_decides() -> None:
    with pytest.raises(ValueError, match="threshold"):
        PlaceMatcher(PLACES, threshold=0.0)
    strict = PlaceMatcher(PLACES, threshold=100.0)
    assert strict.match("bookshop").destination == "l2"
    assert strict.match("bokshop").destination is None


def test_normalize() -> None:
    assert normalize("Where is the Café, please?") == "cafe"
    assert normalize("meeting_room") == "meeting room"
    assert normalize("Toys") == "toy" and normalize("glass") == "glass"
    assert normalize("the") == "the"  # only filler words: kept


@pytest.mark.parametrize("name", ["mall", "lab"])
def test_every_word_of_the_built_in_places_finds_its_destination(name: str) -> None:
    """The words the generators give each destination (name, title, aliases) lead to it and
    to no other one: no two destinations of a place share a word."""
    scenario = load_scenario(name)
    matcher = PlaceMatcher.from_scenario(scenario)
    for dest in scenario.spec.destinations:
        assert dest.title, f"{name}: {dest.name} has no title"
        for words in (dest.name, dest.title, *dest.aliases):
            got = matcher.match(words)
            assert got.destination == dest.name, (words, got.candidates)


def test_the_mall_knows_the_bookshop_by_its_words() -> None:
    matcher = PlaceMatcher.from_scenario(load_scenario("mall"))
    for words in ("books", "Bookshop", "bokshop", "the book shop please"):
        assert matcher.match(words).destination == "l2", words
    assert matcher.match("zzz").destination is None


@pytest.mark.parametrize(
    ("words", "expected"),
    [("bar", None), ("bank", None), ("barber", None), ("bakr", "l1")],
)
def test_words_at_the_edge_of_the_threshold_are_decided_as_a_person_would(
    matcher: PlaceMatcher, words: str, expected: str | None
) -> None:
    """Stated by hand, not from the module's threshold: a bar, a bank or a barber's is not the
    bakery (each scores about 67 against "Bakery"), while "bakr", the bakery typed with a letter
    dropped, is (80). A threshold of 65 sends the visitor asking for the bank to the bakery;
    one of 85 no longer forgives the typo."""
    assert matcher.match(words).destination == expected


@pytest.mark.parametrize(
    ("words", "expected"),
    [
        ("larg hall", "large_hall"),  # holds "hall", but spells most of "large hall"
        ("the large hal", "large_hall"),
        ("hall large", "large_hall"),  # all of its words, in another order
        ("bakery shop", "l1"),  # a word's whole name with more words still finds it
        ("the big hall", "hall"),
        ("lockers room", "lockers"),
    ],
)
def test_a_phrase_with_more_words_than_a_name_goes_where_it_says_most(
    matcher: PlaceMatcher, words: str, expected: str
) -> None:
    assert matcher.match(words).destination == expected


def test_a_phrase_equal_to_a_title_is_not_ambiguous_with_a_longer_one() -> None:
    """ "shoe shop" is one destination's title and all of another's words: the equal one wins
    (the other scores 99, capped below an exact 100)."""
    places = PlaceMatcher([_dest("c2", "Shoe shop"), _dest("c9", "Shoe shop annex")])
    match = places.match("the shoe shop")
    assert (match.destination, match.ambiguous) == ("c2", False)
    assert places.match("shoe shop annex").destination == "c9"


def test_scores_at_their_edges() -> None:
    from guide_agent.places import MIN_PREFIX_CHARS, PREFIX_WEIGHT, score

    assert score("", "cafe") == 0.0 and score("cafe", "") == 0.0
    assert score("cafe", "cafe") == 100.0
    assert score("cafe", "cafes") <= 99.0  # only an equal phrase scores 100
    # three letters are enough to match the start of a longer word, two are not
    assert MIN_PREFIX_CHARS == 3
    assert score("caf", "cafeteria") == pytest.approx(100.0 * PREFIX_WEIGHT)
    assert score("ca", "cafeteria") < 100.0 * PREFIX_WEIGHT
