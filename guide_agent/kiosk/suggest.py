"""What the kiosk offers as a visitor types, and what a typed phrase asks for."""

from __future__ import annotations

from dataclasses import dataclass

from guide_agent.kiosk.models import Suggestion, Suggestions
from guide_agent.places import Candidate, PlaceMatcher, normalize
from svp.scenario import DestinationSpec, Scenario

#: Most suggestions shown while typing.
MAX_SUGGESTIONS = 5
#: Score of a title or alias with a word that starts with what was typed.
PREFIX_SCORE = 95.0
#: Lowest fuzzy score (0-100) offered while typing (typos score 85-95, unrelated words < 75).
MIN_FUZZY_SCORE = 75.0


@dataclass(frozen=True)
class _Words:
    spec: DestinationSpec
    spoken: dict[str, str]  # normalised title or alias -> as written


class Places:
    """The destinations of one scenario, as a visitor at the kiosk names them.

    Suggestions come from the destinations' titles and aliases (never their internal names, which
    visitors do not know): a title or alias with a word that starts with what was typed ("bo":
    Bookshop; "cof": Cafe, by its alias "coffee"), then the fuzzy matches of
    :class:`guide_agent.places.PlaceMatcher` for typos ("bokshop"), best first, at most
    :data:`MAX_SUGGESTIONS`. What a visitor asks for is resolved exactly as the dialogue and the
    agent resolve it (``PlaceMatcher.match``); words that match no destination give the closest
    ones instead of a request.
    """

    def __init__(self, destinations: list[DestinationSpec]) -> None:
        self.matcher = PlaceMatcher(destinations)
        self._by_name: dict[str, _Words] = {}
        for d in destinations:
            spoken = {normalize(d.spoken): d.spoken}  # the title first: it wins a tie
            for alias in d.aliases:
                if normalize(alias):
                    spoken.setdefault(normalize(alias), alias)
            self._by_name[d.name] = _Words(spec=d, spoken=spoken)

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Places:
        return cls(list(scenario.spec.destinations))

    def title(self, name: str) -> str:
        words = self._by_name.get(name)
        return words.spec.spoken if words is not None else name

    def position(self, name: str) -> tuple[float, float] | None:
        words = self._by_name.get(name)
        return None if words is None else words.spec.position

    def suggest(self, text: str, *, seq: int = 0) -> Suggestions:
        """Destinations matching ``text`` so far (empty text: none)."""
        phrase = normalize(text) if text.strip() else ""
        if not phrase:
            return Suggestions(seq=seq, query=text, items=[])
        scored: dict[str, tuple[float, str | None]] = {}
        for name, words in self._by_name.items():
            for norm, spoken in words.spoken.items():
                if any(w.startswith(phrase) for w in (norm, *norm.split())):
                    scored[name] = (PREFIX_SCORE, spoken)
                    break
        for c in self.matcher.rank(text):
            if c.score >= MIN_FUZZY_SCORE and c.score > scored.get(c.name, (0.0, None))[0]:
                scored[c.name] = (c.score, self._spoken_word(c))
        best = sorted(scored.items(), key=lambda kv: -kv[1][0])[:MAX_SUGGESTIONS]
        return Suggestions(
            seq=seq, query=text, items=[self._suggestion(n, word) for n, (_, word) in best]
        )

    def resolve(self, text: str, picked: str | None) -> tuple[str | None, Suggestions | None]:
        """(destination name, None) for a picked suggestion or words that match one; else
        (None, the closest destinations, with a line saying why)."""
        if picked is not None and picked in self._by_name:
            return picked, None
        words = text if text.strip() else (picked or "")
        match = self.matcher.match(words)
        if match.destination is not None:
            return match.destination, None
        items = [self._suggestion(c.name, self._spoken_word(c)) for c in match.candidates]
        shown = " ".join(words.split())
        message = (
            f"“{shown}” could be several places. Which one do you mean?"
            if match.ambiguous
            else f"I don't know a place called “{shown}”. Did you mean one of these?"
        )
        return None, Suggestions(query=words, items=items, unmatched=True, message=message)

    def _spoken_word(self, c: Candidate) -> str | None:
        words = self._by_name.get(c.name)
        return None if words is None else words.spoken.get(c.word)

    def _suggestion(self, name: str, word: str | None) -> Suggestion:
        title = self.title(name)
        matched = word if word is not None and normalize(word) != normalize(title) else None
        return Suggestion(name=name, title=title, matched=matched)
