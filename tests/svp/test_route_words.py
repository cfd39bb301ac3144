"""What the robot calls things: titles with their articles, humane names, no identifiers, and
the grammar the wording table holds (svp/routes/names.py, svp/routes/words.py)."""

from __future__ import annotations

import pytest

from svp.routes.models import Route, RouteStep
from svp.routes.names import humane_name, spoken_names
from svp.routes.words import default_wording
from svp.scenario import LandmarkSpec


@pytest.mark.parametrize(
    ("name", "said"),
    [
        ("nurses_station", "nurses station"),
        ("corridor_left_sign", "corridor left sign"),
        ("bed", "bed"),
        ("doorsign_15", None),  # a number: a name made for files
        ("portrait_e02_5", None),
        ("l2_front_left", None),  # a lone letter and a digit
        ("shop_b", None),
        ("Sign-Lobby", "sign lobby"),
    ],
)
def test_a_name_is_said_only_when_none_of_its_words_is_an_identifier(
    name: str, said: str | None
) -> None:
    assert humane_name(name) == said


def test_a_title_wins_and_an_identifier_without_one_is_never_said() -> None:
    specs = [
        LandmarkSpec(name="doorsign_15", title="X-ray room sign", nodes=["A"]),
        LandmarkSpec(name="portrait_e02_5", nodes=["B"]),
        LandmarkSpec(name="reception_desk", nodes=["C"]),
    ]
    assert spoken_names(specs) == {
        "doorsign_15": "X-ray room sign",
        "reception_desk": "reception desk",
    }


@pytest.mark.parametrize(
    ("title", "the", "this"),
    [
        ("nurses' station", "the nurses' station", "this nurses' station"),
        ("Bookshop sign", "the Bookshop sign", "this Bookshop sign"),
        ("Office 1", "Office 1", "Office 1"),  # a name ending in a number takes no article
        ("Gate A12", "Gate A12", "Gate A12"),
        ("door of Office 1", "the door of Office 1", "this door of Office 1"),
        ("Shop B's front", "Shop B's front", "Shop B's front"),  # a possessive
        ("the lockers", "the lockers", "the lockers"),  # has its article
    ],
)
def test_titles_take_the_article_the_wording_table_gives(title: str, the: str, this: str) -> None:
    w = default_wording()
    assert w.named(title) == the
    assert w.named(title, article="this") == this


@pytest.mark.parametrize(
    ("title", "be"),
    [("the lockers", "are"), ("Toilets", "are"), ("Pharmacy", "is"), ("Cardiology unit", "is")],
)
def test_a_plural_title_is_followed_by_are(title: str, be: str) -> None:
    assert default_wording().be(title) == be


def _said(steps: list[RouteStep], names: dict[str, str], destination: str = "Pharmacy") -> str:
    route = Route(path=[(0.0, 0.0), (10.0, 0.0)], steps=steps)
    return default_wording().say(
        route, destination=destination, pointed=None, centres={}, names=names
    )


def test_a_leg_s_length_is_said_only_when_nothing_marks_where_it_ends() -> None:
    start = RouteStep(action="straight", at=(0.0, 0.0), distance_m=12.0, heading_rad=0.0)
    plain = RouteStep(action="left", at=(12.0, 0.0), distance_m=6.0, turn_deg=90.0)
    marked = plain.model_copy(update={"landmark": "desk"})
    counted = plain.model_copy(update={"ordinal": 2, "way": "corridor"})
    ending = plain.model_copy(update={"at_end": True, "way": "corridor"})
    arrive = RouteStep(action="arrive", at=(12.0, 6.0), side="right", landmark="door")
    names = {"desk": "nurses' station"}
    assert _said([start, plain, arrive], names) == (
        "Walk straight ahead for about 10 metres. Then turn left. The Pharmacy is on your right."
    )
    assert _said([start, marked, arrive], names) == (
        "Walk straight ahead. Then turn left at the nurses' station. The Pharmacy is on your right."
    )
    assert "Then take the second corridor on your left." in _said([start, counted, arrive], names)
    assert "At the end of the corridor, turn left." in _said([start, ending, arrive], names)
    # an arrival nothing marks (an exit): the last leg's length is said
    exit_ = RouteStep(action="arrive", at=(12.0, 6.0))
    assert _said([start, marked, exit_], names).endswith(
        "at the nurses' station and walk about 6 metres. The Pharmacy is straight ahead."
    )


def test_an_untitled_landmark_is_left_out_of_the_words() -> None:
    start = RouteStep(
        action="straight", at=(0.0, 0.0), distance_m=8.0, heading_rad=0.0, landmark="p_e02_5"
    )
    passed = RouteStep(action="arrive", at=(8.0, 0.0), side="left", landmark="door", ordinal=3)
    text = _said([start, passed], {}, destination="the lockers")
    assert text == "Walk straight ahead. The lockers are the third on your left."
    assert "e02" not in text


def test_distances_are_said_rounded_as_people_say_them() -> None:
    """Whole metres under 10 (never "0 metres"), then to the nearest 5."""
    w = default_wording()
    said = [w.distance(m) for m in (None, 0.4, 1.4, 1.6, 7.6, 9.4, 12.4, 23.0, 38.0)]
    assert said == [
        "1 metre",
        "1 metre",
        "1 metre",
        "2 metres",
        "8 metres",
        "9 metres",
        "10 metres",
        "25 metres",
        "40 metres",
    ]


def test_pointing_at_a_landmark_with_no_name_says_none() -> None:
    w = default_wording()
    assert w.look(None) == w.look("") == "Look over there."
    assert w.check_seen(None) == "Do you see it?"
    assert w.look("Bookshop sign") == "Look over there: the Bookshop sign."
    assert w.check_seen("Bookshop sign") == "Do you see the Bookshop sign?"


def test_how_sharp_a_turn_is_said() -> None:
    from svp.routes.words import SHARP_TURN_DEG, SLIGHT_TURN_DEG, _how

    assert (SLIGHT_TURN_DEG, SHARP_TURN_DEG) == (60.0, 135.0)
    assert [_how(d) for d in (None, 59.9, 60.0, 90.0, 135.0, 150.0)] == [
        "normal",  # a turn of unknown angle is a plain turn
        "slight",
        "normal",
        "normal",
        "normal",
        "sharp",
    ]
