r"""systemd's word syntax for ``ExecStart=`` and ``Environment=`` values (pure).

What systemd.syntax(7) and systemd.service(5) define, for what the supervisor
runs: words separated by whitespace, single and double quotes (which may
start mid-word), C escapes (``\n``, ``\t``, ``\\``, ``\"``, ``\xHH``, ...),
``%`` specifiers, and in command lines ``$NAME`` (a word of its own: the
variable's value split at whitespace, zero or more arguments), ``${NAME}``
(anywhere: the exact value, one argument) and ``$$`` (a literal ``$``).
Functions raise :class:`ValueError` with a one-line reason; the unit parser
turns it into a :class:`~runtime.supervisor.unit_syntax.UnitError` naming file and key.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

_WHITESPACE = " \t\n\r"
_SIMPLE_ESCAPES = {"a": "\a", "b": "\b", "f": "\f", "n": "\n", "r": "\r", "t": "\t",
                   "v": "\v", "\\": "\\", '"': '"', "'": "'", "s": " ", " ": " ", ";": ";"}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
# ExecStart= prefixes (systemd.service(5), "Table 1"): "-" ignores a failing exit code;
# "@" passes the second word as argv[0]; ":" turns off variable expansion; "+", "!"
# and "!!" are about privileges, which a supervisor running as one user does not change.
EXEC_PREFIXES = "-@:+!"


def _unescape(text: str, i: int) -> tuple[str, int]:
    """The character of the escape at ``text[i]`` (just after the backslash) and the next index."""
    if i >= len(text):
        raise ValueError("a backslash ends the value")
    c = text[i]
    if c in _SIMPLE_ESCAPES:
        return _SIMPLE_ESCAPES[c], i + 1
    if c == "x" and re.fullmatch(r"[0-9A-Fa-f]{2}", text[i + 1:i + 3]):
        return chr(int(text[i + 1:i + 3], 16)), i + 3
    if c in "01234567" and re.fullmatch(r"[0-7]{3}", text[i:i + 3]):
        return chr(int(text[i:i + 3], 8)), i + 3
    if c in "uU":
        digits = 4 if c == "u" else 8
        hex_text = text[i + 1:i + 1 + digits]
        if re.fullmatch(rf"[0-9A-Fa-f]{{{digits}}}", hex_text):
            return chr(int(hex_text, 16)), i + 1 + digits
    raise ValueError(f"unknown escape \\{c}")


def split_words(text: str) -> list[str]:
    """Split a value into words: whitespace separates, quotes group, C escapes resolve."""
    words: list[str] = []
    i, n = 0, len(text)
    while True:
        while i < n and text[i] in _WHITESPACE:
            i += 1
        if i >= n:
            return words
        word: list[str] = []
        while i < n and text[i] not in _WHITESPACE:
            c = text[i]
            if c in "\"'":
                end_quote, i = c, i + 1
                while True:
                    if i >= n:
                        raise ValueError(f"unterminated {end_quote} quote")
                    if text[i] == end_quote:
                        i += 1
                        break
                    if text[i] == "\\":
                        ch, i = _unescape(text, i + 1)
                        word.append(ch)
                    else:
                        word.append(text[i])
                        i += 1
            elif c == "\\":
                ch, i = _unescape(text, i + 1)
                word.append(ch)
            else:
                word.append(c)
                i += 1
        words.append("".join(word))


def expand_specifiers(text: str, specifiers: Mapping[str, str]) -> str:
    """Replace ``%x`` specifiers (``%%`` is a literal ``%``); an unknown one is an error."""
    out: list[str] = []
    i = 0
    while i < len(text):
        c = text[i]
        if c != "%":
            out.append(c)
            i += 1
            continue
        if i + 1 >= len(text):
            raise ValueError("a lone % ends the value (write %% for a percent sign)")
        key = text[i + 1]
        if key == "%":
            out.append("%")
        elif key in specifiers:
            out.append(specifiers[key])
        else:
            raise ValueError(f"specifier %{key} is not supported here "
                             f"(known: {', '.join('%' + k for k in sorted(specifiers))}, %%)")
        i += 2
    return "".join(out)


def parse_environment(value: str) -> list[tuple[str, str]]:
    """``Environment=`` assignments, in order (``$`` is not special there)."""
    pairs: list[tuple[str, str]] = []
    for word in split_words(value):
        name, sep, val = word.partition("=")
        if not sep or not _NAME.fullmatch(name):
            raise ValueError(f"not a NAME=VALUE assignment: {word!r}")
        pairs.append((name, val))
    return pairs


def parse_environment_file(text: str) -> list[tuple[str, str]]:
    """``EnvironmentFile=`` contents: ``NAME=VALUE`` lines; ``#``/``;`` comments; quotes strip."""
    pairs: list[tuple[str, str]] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line[0] in "#;":
            continue
        name, sep, val = line.partition("=")
        name = name.strip()
        if name.startswith("export "):
            name = name[len("export "):].strip()
        if not sep or not _NAME.fullmatch(name):
            raise ValueError(f"line {number}: not a NAME=VALUE assignment: {line!r}")
        val = val.strip()
        if len(val) >= 2 and val[0] == val[-1] and val[0] in "\"'":
            val = val[1:-1]
        pairs.append((name, val))
    return pairs


def _expand_exact(word: str, env: Mapping[str, str]) -> str:
    """``${NAME}`` anywhere in ``word`` replaced by the value ('' when unset); ``$$`` -> ``$``."""
    out: list[str] = []
    i = 0
    while i < len(word):
        if word.startswith("$$", i):
            out.append("$")
            i += 2
        elif word.startswith("${", i):
            end = word.find("}", i + 2)
            name = word[i + 2:end] if end >= 0 else ""
            if end < 0 or not _NAME.fullmatch(name):
                raise ValueError(f"bad variable reference in {word!r}")
            out.append(env.get(name, ""))
            i = end + 1
        else:
            out.append(word[i])
            i += 1
    return "".join(out)


def expand_variables(words: list[str], env: Mapping[str, str]) -> list[str]:
    """Expand ``$NAME`` words (split at whitespace) and ``${NAME}`` (exact) in a command line."""
    argv: list[str] = []
    for word in words:
        if word.startswith("$") and _NAME.fullmatch(word[1:]):
            argv.extend(env.get(word[1:], "").split())
        else:
            argv.append(_expand_exact(word, env))
    return argv


def exec_prefixes(first_word: str) -> tuple[str, str]:
    """Split the special-prefix characters off an ``ExecStart=`` command's first word."""
    i = 0
    while i < len(first_word) and first_word[i] in EXEC_PREFIXES:
        i += 1
    return first_word[:i], first_word[i:]
