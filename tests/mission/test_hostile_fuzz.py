"""Fuzzing the mission loader: mutated copies of the shipped missions (from a
fixed seed, bounded in count and time) must each load or end in
:class:`~perception.errors.InputErrors` whose every line is one located
``found X, expected Y`` message — never another exception, never a hang."""

from __future__ import annotations

import random
import re
import time
from pathlib import Path

import pytest

from mission.spec import MissionSpec, load_mission_text
from perception.errors import InputErrors

MISSIONS = Path(__file__).resolve().parents[2] / "mission" / "missions"
SEED = 12
COUNT = 150
#: A hang guard, not a speed claim: a mission loads in milliseconds, the
#: alias bombs this catches ran for 30 s and more; generous enough for a
#: machine busy with other work.
SECONDS_PER_FILE = 15.0
SECONDS_IN_ALL = 120.0

HOSTILE_VALUES = [
    "1:30", "0x32", "010", "0b11", "9" * 5000, "-" + "9" * 40, "1e400", ".nan", "-.inf", "~",
    "yes", "off", "!!int abc", "!!float abc", "!!bool maybe", "!!timestamp yesterday",
    "!!python/object:os.system {}", "!foo bar", "!!binary aGVsbG8=", "!!set {a, b}", "[", "{",
    "*nothing", "&a [*a]", '"\\0"', '"a\\x00b"', "'" + "x" * 20_000 + "'", "a" * 5000,
    "[" * 300 + "]" * 300, "{a: " * 80 + "1" + "}" * 80, "2024-01-01", "1e-9", "-1", "0",
    "os:system", "this:x", "../../../etc/passwd", "<<: *x", "? [a, b]\n: c",
]


def _lines(text: str) -> list[str]:
    return text.split("\n")


def _mutate(text: str, rng: random.Random) -> tuple[str, str]:
    """One random damage to a mission text: (new text, what was done)."""
    lines = _lines(text)
    value_lines = [i for i, line in enumerate(lines)
                   if re.match(r"\s*[\w-]+:\s*\S", line) and not line.lstrip().startswith("#")]
    op = rng.choice(["delete", "duplicate", "swap", "tag", "value", "nest", "bomb", "indent",
                     "chars", "truncate", "several"])
    if op == "several":
        for _ in range(rng.randint(2, 4)):
            text, _what = _mutate(text, rng)
        return text, "several mutations"
    i = rng.randrange(len(lines))
    if op == "delete":
        del lines[i]
    elif op == "duplicate":
        lines.insert(i, lines[i])
    elif op == "swap" and len(value_lines) >= 2:
        a, b = rng.sample(value_lines, 2)
        ka, _, va = lines[a].partition(":")
        kb, _, vb = lines[b].partition(":")
        lines[a], lines[b] = f"{ka}:{vb}", f"{kb}:{va}"
    elif op in ("tag", "value", "nest", "bomb") and value_lines:
        j = rng.choice(value_lines)
        key, _, value = lines[j].partition(":")
        if op == "tag":
            tag = rng.choice(["!foo", "!!int", "!!float", "!!bool", "!!timestamp", "!!str",
                              "!!map", "!!seq", "!!python/name:os.system", "!"])
            lines[j] = f"{key}: {tag} {value.strip()}" if rng.random() < 0.7 else \
                f"{tag} {key.strip()}:{value}"
        elif op == "value":
            lines[j] = f"{key}: {rng.choice(HOSTILE_VALUES)}"
        elif op == "nest":
            depth = rng.choice([10, 60, 2000])
            lines[j] = f"{key}: " + "[" * depth + "1" + "]" * depth
        else:  # an alias bomb under the key
            bomb = ['a0: &a0 [x, x, x, x, x, x, x, x, x]']
            bomb += [f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]" for k in range(1, 9)]
            indent = " " * (len(key) - len(key.lstrip()) + 2)
            lines[j] = f"{key}:\n" + "\n".join(indent + b for b in bomb)
    elif op == "indent":
        lines[i] = " " * rng.choice([1, 3, 7]) + lines[i]
    elif op == "chars":
        pos = rng.randrange(len(text))
        junk = rng.choice(["\t", "\0", "\x07", "'", '"', ":", "- ", "&x ", "*x ", "%", "@", "`",
                           "\ufeff", "\u2028", "\\", "{", "}", "]"])
        return text[:pos] + junk + text[pos:], f"inserted {junk!r} at {pos}"
    elif op == "truncate":
        return text[:rng.randrange(len(text))], "truncated"
    return "\n".join(lines), f"{op} at line {i + 1}"


def _cases() -> list[tuple[str, str, str]]:
    rng = random.Random(SEED)
    sources = sorted(MISSIONS.glob("*.yaml"))
    texts = {p.name: p.read_text(encoding="utf-8") for p in sources}
    cases = []
    for n in range(COUNT):
        name = sources[n % len(sources)].name
        text, what = _mutate(texts[name], rng)
        cases.append((name, text, what))
    return cases


def _check_message(message: str, source: str) -> None:
    assert "\n" not in message, message
    assert message.startswith((source, "--set")), message
    assert "found " in message and "expected " in message, message
    assert "Traceback" not in message, message


def test_mutated_missions_load_or_say_what_is_wrong_in_one_line():
    outcomes = {"loaded": 0, "rejected": 0}
    started = time.monotonic()
    for n, (name, text, what) in enumerate(_cases()):
        source = f"fuzz-{n}-{name}"
        t0 = time.monotonic()
        try:
            spec = load_mission_text(text, source=source, base_dir=MISSIONS)
        except InputErrors as exc:
            assert exc.errors, (n, what)
            for error in exc.errors:
                _check_message(str(error), source)
            outcomes["rejected"] += 1
        except Exception as exc:  # the bug this test is for
            pytest.fail(f"mutation {n} of {name} ({what}) raised {type(exc).__name__}: {exc}")
        else:
            assert isinstance(spec, MissionSpec)
            outcomes["loaded"] += 1
        assert time.monotonic() - t0 < SECONDS_PER_FILE, (n, name, what)
    # the mutations are hostile enough to be rejected mostly, not always
    assert outcomes["rejected"] > COUNT // 2, outcomes
    assert time.monotonic() - started < SECONDS_IN_ALL, outcomes


def test_mutated_overrides_say_what_is_wrong_in_one_line():
    rng = random.Random(SEED + 1)
    keys = ["parameters.F", "parameters.target", "parameters.models_dir", "world", "states",
            "states.SEARCH.class", "states.INIT.params", "control.yaw", "events", "vehicle"]
    text = (MISSIONS / "offline_scripted.yaml").read_text(encoding="utf-8")
    for n in range(40):
        override = f"{rng.choice(keys)}={rng.choice(HOSTILE_VALUES)}"
        t0 = time.monotonic()
        try:
            load_mission_text(text, source="m.yaml", base_dir=MISSIONS, overrides=[override])
        except InputErrors as exc:
            for error in exc.errors:
                _check_message(str(error), "m.yaml")
        except Exception as exc:
            pytest.fail(f"--set {override[:80]!r} raised {type(exc).__name__}: {exc}")
        assert time.monotonic() - t0 < SECONDS_PER_FILE, override[:80]
