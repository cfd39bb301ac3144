"""What people call places: resolves a typed or spoken phrase ("bokshop", "where are the toys")
to a scenario destination, or to a few "did you mean ...?" suggestions, for dialogues and the agent.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Iterable
from dataclasses import dataclass

from rapidfuzz import fuzz

from svp.scenario import DestinationSpec, Scenario, ScenarioSpec

#: Lowest score (0-100) that resolves a phrase to a destination.
THRESHOLD = 80.0
#: A runner-up destination this close to the best makes the phrase ambiguous.
AMBIGUITY_MARGIN = 2.0
#: How many destinations a "did you mean" names.
SUGGESTIONS = 3
#: Phrases this long or longer may match the start of a word.
MIN_PREFIX_CHARS = 3
#: Weight of a match against the start of a word (below a full match).
PREFIX_WEIGHT = 0.9
#: Words that say nothing about where (dropped from both sides).
FILLER_WORDS = frozenset(
    "a an the to please where wheres is are i im want would like go get find looking for "
    "me my can could you how do we way".split()
)
_NOT_WORD = re.compile(r"[\W_]+")


def normalize(text: str) -> str:
    """The form phrases are compared in: "Where is the Café?" is "cafe".

    Both sides are normalised: lower case, accents dropped, anything not a letter or digit is a
    space (``meeting_room`` is "meeting room"), a few filler words dropped ("where is the bookshop
    please" is "bookshop"), and a plural ``s`` dropped from words of four letters or more ("toys"
    is "toy", "lockers" is "locker"). A phrase that is only filler words is kept as it is.
    """
    decomposed = unicodedata.normalize("NFKD", text.casefold())
    bare = "".join(c for c in decomposed if not unicodedata.combining(c))
    words = _NOT_WORD.sub(" ", bare).split()
    kept = [w for w in words if w not in FILLER_WORDS] or words
    return " ".join(_singular(w) for w in kept)


def _singular(word: str) -> str:
    """A crude plural ``s`` dropped ("toys", "lockers"; not "glass", "bus")."""
    if len(word) >= 4 and word.endswith("s") and not word.endswith("ss"):
        return word[:-1]
    return word


def score(phrase: str, word: str) -> float:
    """Score (0-100) of a normalised ``phrase`` against a normalised ``word``, the highest of:

    * ``fuzz.ratio``: the whole phrase with a typo or two ("bokshop" ~ "bookshop": 93);
    * ``fuzz.token_set_ratio``: the same words in another order, or one side's words all among the
      other's ("shoe" ~ "shoe shop", "office" ~ "office 1"); a phrase holding all of a word's words
      and more counts at most as a word's start (90), so "larg hall" is the large hall, not "hall";
    * for phrases of at least :data:`MIN_PREFIX_CHARS` characters, :data:`PREFIX_WEIGHT` x the
      ratio against the start of each word ("books" ~ "bookshop": 90, "elev" ~ "elevators": 90);
      not its middle ("ice" is not "office"), and not for shorter phrases ("x" is not "exit").

    Only a phrase equal to the word scores 100; any other score is capped at 99.
    """
    if not phrase or not word:
        return 0.0
    if phrase == word:
        return 100.0
    in_set = fuzz.token_set_ratio(phrase, word)
    if set(word.split()) < set(phrase.split()):
        # the phrase says more than this word: "larg hall" holds "hall", but it spells most of
        # "large hall"; weighed as a word's start is, so the fuller match wins
        in_set = min(in_set, PREFIX_WEIGHT * 100.0)
    best = max(fuzz.ratio(phrase, word), in_set)
    if len(phrase) >= MIN_PREFIX_CHARS:
        for w in {*word.split(), word.replace(" ", "")}:
            if len(w) > len(phrase):
                best = max(best, PREFIX_WEIGHT * fuzz.ratio(phrase, w[: len(phrase)]))
    return min(best, 99.0)


@dataclass(frozen=True)
class Candidate:
    """One destination and how well a phrase matched it."""

    name: str  # the destination's name in the scenario
    spoken: str  # what the robot calls it (its title)
    score: float  # 0-100
    word: str  # which of its words (normalised) matched best

    @property
    def label(self) -> str:
        """What to show a visitor: the title, with the name when it differs ("Bookshop (l2)")."""
        if normalize(self.spoken) == normalize(self.name):
            return self.spoken
        return f"{self.spoken} ({self.name})"


@dataclass(frozen=True)
class PlaceMatch:
    """What a phrase resolved to: ``destination`` (a scenario destination name) or None, and
    the closest destinations, best first (always some when the scenario has any)."""

    query: str
    destination: str | None
    candidates: tuple[Candidate, ...]
    ambiguous: bool = False

    @property
    def best(self) -> Candidate | None:
        return self.candidates[0] if self.candidates else None

    @property
    def exact(self) -> bool:
        """The phrase was the destination's name itself."""
        return self.destination is not None and self.destination == self.query

    def did_you_mean(self) -> str:
        """ "did you mean: Bookshop (l2), Bakery (l1)?" (empty when there is nothing to offer)."""
        if not self.candidates:
            return ""
        return f"did you mean: {', '.join(c.label for c in self.candidates)}?"

    def reason(self) -> str:
        """Why the phrase is no destination, with the suggestions (one line)."""
        what = (
            f"{self.query!r} could be several destinations"
            if self.ambiguous
            else f"unknown destination {self.query!r}"
        )
        hint = self.did_you_mean()
        return f"{what}; {hint}" if hint else f"{what}; this scenario has no destinations"


@dataclass(frozen=True)
class _Place:
    name: str
    spoken: str
    words: tuple[str, ...]


class PlaceMatcher:
    """Resolves phrases to the destinations of one scenario.

    Each destination is known by its ``name`` (``l2``, ``meeting_room``), its ``title``
    ("Bookshop") and its ``aliases`` ("books", "bookstore"); see ``DestinationSpec`` and
    docs/interfaces.md. A phrase is scored (:func:`score`, after :func:`normalize`) against every
    one of those words with rapidfuzz; a destination's score is its best word's. :meth:`match`
    returns the best destination and the closest few, so a dialogue can ask "did you mean ...?"
    and the agent can serve "bokshop" as the bookshop.
    """

    def __init__(
        self,
        destinations: Iterable[DestinationSpec],
        *,
        threshold: float = THRESHOLD,
        margin: float = AMBIGUITY_MARGIN,
        suggestions: int = SUGGESTIONS,
    ) -> None:
        if not 0.0 < threshold <= 100.0:
            raise ValueError(f"threshold must be in (0, 100], not {threshold:g}")
        self.threshold = threshold
        self.margin = margin
        self.suggestions = max(1, suggestions)
        self._places: list[_Place] = []
        for d in destinations:
            words = [normalize(w) for w in (d.name, d.title or "", *d.aliases)]
            unique = tuple(dict.fromkeys(w for w in words if w))
            self._places.append(_Place(name=d.name, spoken=d.spoken, words=unique))
        self._by_name = {p.name: p for p in self._places}

    @classmethod
    def from_scenario(
        cls, scenario: Scenario | ScenarioSpec, *, threshold: float = THRESHOLD
    ) -> PlaceMatcher:
        spec = scenario.spec if isinstance(scenario, Scenario) else scenario
        return cls(spec.destinations, threshold=threshold)

    @property
    def names(self) -> list[str]:
        return [p.name for p in self._places]

    def rank(self, text: str) -> list[Candidate]:
        """Every destination scored against ``text``, best first (scenario order on ties)."""
        phrase = normalize(text)
        ranked = []
        for place in self._places:
            scored = [(score(phrase, w), w) for w in place.words]
            s, word = max(scored, key=lambda sw: sw[0]) if scored else (0.0, "")
            ranked.append(Candidate(name=place.name, spoken=place.spoken, score=s, word=word))
        ranked.sort(key=lambda c: -c.score)  # stable: scenario order among equals
        return ranked

    def match(self, text: str) -> PlaceMatch:
        """The destination ``text`` means, or None with the closest few.

        The best destination is the answer when it scores at least ``threshold``
        (:data:`THRESHOLD`) and no other destination scores within ``margin``
        (:data:`AMBIGUITY_MARGIN`) of it (a destination scoring 100 is only rivalled by another
        scoring 100, so "hall" is the destination called "hall" even when another one is the
        "large hall"); otherwise there is no answer, and the closest ``suggestions``
        (:data:`SUGGESTIONS`) destinations (every close rival, when ambiguous) are the
        suggestions ("did you mean ...?"). The threshold, 80, sits between what a typo or two, a
        plural or a word's start score on the built-in places (85-95) and what unrelated words
        score (at most 75 in the tests: "bar" ~ "bread"; "moon", "pizza" and "zzz" stay below 55).
        """
        if text in self._by_name:  # a destination name as it is: no fuzz
            place = self._by_name[text]
            exact = Candidate(name=text, spoken=place.spoken, score=100.0, word=normalize(text))
            return PlaceMatch(query=text, destination=text, candidates=(exact,))
        ranked = self.rank(text)
        few = tuple(ranked[: self.suggestions])
        if not ranked or ranked[0].score < self.threshold:
            return PlaceMatch(query=text, destination=None, candidates=few)
        best = ranked[0]
        # a word equal to one destination's is never ambiguous with words that only resemble
        floor = best.score if best.score >= 100.0 else best.score - self.margin
        rivals = [c for c in ranked[1:] if c.score >= floor]
        if rivals:
            close = tuple([best, *rivals][: max(self.suggestions, 1 + len(rivals))])
            return PlaceMatch(query=text, destination=None, candidates=close, ambiguous=True)
        return PlaceMatch(query=text, destination=best.name, candidates=few)
